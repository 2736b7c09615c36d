# A slowly growing valve deposit (3.38), compressed in time: 240 deposit days per simulated hour, so
# the scale grows 0.025 per deposit day from a clean valve and reaches the dissertation's deposit
# (scale 1) after 40 deposit days = 10 simulated minutes, under the chapter-3 experiment (70 % load,
# r_e = U[-4, 4] % on the speed reference).
#
# A scenario file (flat keys: gt_sim/gt_sim/scenario.py PARAMETER_DEFAULTS), not a --params-file:
#   ros2 run gt_sim sim_node --ros-args -p scenario_file:=$(ros2 pkg prefix gt_sim)/share/gt_sim/config/deposit_growth.yaml
# or its text as the scenario_yaml of ~/set_scenario.
load_fraction: 0.7
excitation_r_e_amp_pct: 4.0
fault_enabled: true
fault_scale: 0.0
fault_growth_per_day: 0.025
fault_days_per_hour: 240.0
