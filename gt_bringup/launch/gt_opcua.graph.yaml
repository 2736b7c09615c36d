# The gt graph of a unit served over OPC UA: the bridge to the unit's control system instead of the
# simulator, online identification, outer-loop controller (+ the recorder with record, + the dashboard page
# with --dashboard / dashboard:=true). The unit profile (its opcua: section) is required.
# Run: python ros2_ws/tools/launcher.py gt_bringup/launch/gt_opcua.graph.yaml --unit-profile unit.yaml
#  or: ros2 launch gt_bringup gt.launch.py graph:=gt_opcua.graph.yaml unit_profile:=unit.yaml
# use_sim_time: true follows the /clock the bridge publishes from the unit's simulated-time tag (a plant
# emulator); a real unit has none: give use_sim_time:=false (the launcher: --use-sim-time false).
namespace: /gt
use_sim_time: true
nodes:
  - name: bridge
    package: gt_plant
    executable: opcua_bridge
    params: [opcua_bridge.yaml]
    # the bridge owns /clock (from the unit's sim_time tag) and never runs on sim time
    parameters: {use_sim_time: false}
    unit_profile: true
  - name: ident
    package: gt_ident
    executable: ident_node
    params: [ident.yaml]
    unit_profile: true
    # the outer loop as the plant applied it (the echo tags), not as the controller asked for it
    remaps: {outer_loop: plant/applied}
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
