# gt_ident recorder parameters (gt_ident/gt_ident/bag/recorder.py).
/**:
  ros__parameters:
    output: "bags/gt_run"          # bag folder; must not exist (or be empty)
    topic_regex: ""                # empty: the node's namespace's topics (/gt/.*), /diagnostics and /clock
    diagnostics_scope: "unit"      # unit: of /diagnostics only the statuses of this namespace's nodes; all: every one
    exclude_regex: ""
    chunk_size: 65536              # bytes per zstd chunk
    max_bag_size: 0                # split at this many bytes (0 = never)
    max_bag_duration_s: 0.0        # split after this much recorded time (0 = never)
    flush_period_s: 1.0            # wall seconds between forced chunk flushes (max loss on kill -9)
    discovery_period_s: 0.5
    stop_drain_s: 4.0              # on SIGINT / SIGTERM: take what is queued (until 0.2 s quiet, at most this long)
    queue_depth: 0                 # per-topic reader queue: 0 = KEEP_ALL (nothing overwritten in the recorder)
