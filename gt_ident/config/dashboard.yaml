# gt_ident dashboard parameters (gt_ident/gt_ident/dashboard/node.py); installed in share/gt_ident/config; all read-only.
/**:
  ros__parameters:
    port: 5006            # http://127.0.0.1:5006/
    address: "127.0.0.1"
    window_s: 300.0       # strip-chart width [s of unit time]
    update_ms: 1000       # page refresh [ms]; each refresh re-renders every chart in the browser (~0.25 core-s in headless Chromium)
    max_samples: 6000
    cpu_priority: "low"   # normal | low (nice 10) | idle (SCHED_IDLE)
