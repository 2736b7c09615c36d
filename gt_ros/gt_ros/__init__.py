"""gt_ros: the ROS shell shared by every gt node (see setup.py for why it is a package of its own).

- :mod:`gt_ros.params`: ``describe`` -- parameter descriptors with description, range and read-only flag.
- :mod:`gt_ros.run`: ``stop_on_signals`` and ``run_node`` -- init, construct (a bad configuration: exit 2),
  spin until SIGINT/SIGTERM or the node is finished, shut down in order (exit 0, no traceback).
- :mod:`gt_ros.diagnostics`: ``status_name`` / ``in_namespace`` -- a status names its node fully qualified, so
  several units can share /diagnostics and each consumer keeps its own unit's entries.
- :mod:`gt_ros.status_msgs`: ``diagnostics_array`` / ``stamped_array`` -- the /diagnostics message a node publishes.
- :mod:`gt_ros.qos`: the QoS of status, commands and /diagnostics (transient-local, deep: restarts lose nothing).
- :mod:`gt_ros.service_call`: ``call`` -- a request sent again while unanswered (the middleware drops a response
  to a client it has not matched yet).
- :mod:`gt_ros.entry`: ``run_quietly`` -- the console entry point that stops quietly during slow imports.
"""
