# The gt graph: simulator, online identification, outer-loop controller (+ the recorder with record,
# + the dashboard page with --dashboard / dashboard:=true).
# Run: python ros2_ws/tools/launcher.py gt_bringup/launch/gt.graph.yaml [--record bags/run1]
#  or: ros2 launch gt_bringup gt.launch.py [record:=bags/run1]
# Parameter files are each package's own (share/<package>/config/).
namespace: /gt
use_sim_time: true
nodes:
  - name: sim
    package: gt_sim
    executable: sim_node
    params: [sim.yaml]
    # the simulator owns /clock and never runs on sim time; it starts once ident and control listen
    parameters: {use_sim_time: false, min_subscribers: 2, min_excitation_subscribers: 1}
    record_parameters: {min_truth_subscribers: 1}   # ... and the recorder
  - name: ident
    package: gt_ident
    executable: ident_node
    params: [ident.yaml]
    unit_profile: true
  - name: control
    package: gt_control
    executable: control_node
    params: [control.yaml]
    unit_profile: true
  - name: recorder
    package: gt_ident
    executable: recorder
    params: [recorder.yaml]
    when: record
  - name: dashboard
    package: gt_ident
    executable: dashboard
    params: [dashboard.yaml]
    when: dashboard            # --dashboard / dashboard:=true: the page at http://127.0.0.1:5006/
