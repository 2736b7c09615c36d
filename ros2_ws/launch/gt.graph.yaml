# The gt graph: simulator, online identification, outer-loop controller.
# Run: python ros2_ws/tools/launcher.py ros2_ws/launch/gt.graph.yaml   (or: ros2 launch gt_sim gt.launch.py)
# One unit, one 10 Hz stream: ident and control read the unit profile set in ident.yaml / control.yaml
# (unit_profile: gt_sim; another unit: --set ident.unit_profile:=PATH --set control.unit_profile:=PATH).
namespace: /gt
use_sim_time: true
nodes:
  - name: sim
    package: gt_sim
    executable: sim_node
    params: [sim.yaml]
    parameters: {min_subscribers: 2, min_excitation_subscribers: 1}   # start once ident and control listen
  - name: ident
    package: gt_ident
    executable: ident_node
    params: [ident.yaml]
  - name: control
    package: gt_control
    executable: control_node
    params: [control.yaml]
