# Unit profile of the simulated unit, generated from gt_sim's parameters by
#   python -m gt_sim.unit_profile > gt_sim/profiles/gt_sim.yaml
# (checked against them by tests/gt_sim/test_unit_profile.py; do not edit by hand).
unit: gt_sim
sample_period_s: 0.1
signals:
  speed: {topic: /gt/signals, field: n_gp_pct, unit: pct}
  speed_ref: {topic: /gt/signals, field: speed_ref_pct, unit: pct, includes_excitation: true}
  speed_excitation: {topic: /gt/excitation, field: r_e_pct, unit: pct}
  fuel_command:
    topic: /gt/signals
    field: fuel_demand_pct
    unit: pct
    range: [0.0, 100.0]
  fuel_excitation: {topic: /gt/excitation, field: u_e1_pct, unit: pct}
  t5: {topic: /gt/signals, field: t5_k, unit: K}
  t5_ref: {topic: /gt/signals, field: t5_ref_k, unit: K}
  p2: {topic: /gt/signals, field: p2_kpa, unit: kPa}
  vigv_command: {topic: /gt/signals, field: vigv_cmd_deg, unit: deg}
  vigv_excitation: {topic: /gt/excitation, field: u_e2_deg, unit: deg}
  load_fraction: {topic: /gt/signals, field: load_fraction, unit: fraction}
  load_power: {topic: /gt/signals, field: load_power_mw, unit: MW}
  load_disturbance: {topic: /gt/excitation, field: omega_d_mw, unit: MW}
  lube_oil_pressure: {topic: /gt/signals, field: lube_oil_pressure_kpa, unit: kPa}
  bearing_temperature_23: {topic: /gt/signals, field: t_brg23_k, unit: K}
  bearing_temperature_thrust: {topic: /gt/signals, field: t_gpthrust_k, unit: K}
  excitation_active: {topic: /gt/excitation, field: active, unit: flag}
speed_controller: {kp: 1.2, ti_s: 4.0, tf_s: 0.2, discretisation: zoh}
valve_map:
  form: polynomial
  coefficients: [0.0, 0.3, 0.7886, -1.2747, 1.1861]
  u_range: [0.0, 100.0]
operating_range:
  load_fraction: [0.4, 0.9]
load_bins: {width: 0.1}
identification:
  window: 8192
  hop: 4096
  tau: 0.02
  confidence: 0.95
  validate_fraction: 0.25
  model: {n_a: 3, n_b: 2, n_e: 5, M: 9, td: 1}
models: {cobra_period_s: 0.1, outer_loop_period_s: 0.1}
