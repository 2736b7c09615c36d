# gt_ident player parameters (gt_ident/gt_ident/bag/player.py).
/**:
  ros__parameters:
    bag: ""                        # bag folder or .mcap file (required)
    rate: 1.0                      # x recorded speed; 0 = as fast as possible (dynamic)
    loop: false                    # start again at the end (dynamic)
    paused: false                  # also ~/pause, ~/resume, ~/toggle_paused (dynamic)
    start_s: 0.0                   # offsets from the first recorded log time
    end_s: -1.0                    # < 0: to the end
    qos_mode: "recorded"           # recorded | reliable_ack (KEEP_ALL, wait for every reader's acknowledgement)
    ack_window: 1000               # reliable_ack: messages between waits (each wait: until the next heartbeat)
    publish_clock: true
    clock_source: "log_time"       # log_time | header_stamp
    clock_period_s: 0.0            # 0: a /clock message at every new recorded time
    min_subscribers: 0             # wait for this many readers per topic before playing
    wait_timeout_s: 10.0
    start_delay_s: 0.5
    ack_timeout_s: 30.0            # longest wait for acknowledgements (per window and at the end)
