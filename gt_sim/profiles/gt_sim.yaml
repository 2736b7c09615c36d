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
opcua:
  endpoint: opc.tcp://127.0.0.1:4840/gt/gt_sim
  security:
    policy: Basic256Sha256
    mode: SignAndEncrypt
  certificate: opcua/bridge_cert.der
  private_key: opcua/bridge_key.pem
  trusted: opcua/trusted
  user:
    name: gt-writer
    password_env: GT_OPCUA_PASSWORD
  read:
    speed: ns=2;s=gt_sim.Speed
    speed_ref: ns=2;s=gt_sim.SpeedRef
    speed_excitation: ns=2;s=gt_sim.SpeedExcitation
    fuel_command: ns=2;s=gt_sim.FuelCommand
    fuel_excitation: ns=2;s=gt_sim.FuelExcitation
    t5: ns=2;s=gt_sim.T5
    t5_ref: ns=2;s=gt_sim.T5Ref
    p2: ns=2;s=gt_sim.P2
    vigv_command: ns=2;s=gt_sim.VigvCommand
    vigv_excitation: ns=2;s=gt_sim.VigvExcitation
    load_fraction: ns=2;s=gt_sim.LoadFraction
    load_power: ns=2;s=gt_sim.LoadPower
    load_disturbance: ns=2;s=gt_sim.LoadDisturbance
    lube_oil_pressure: ns=2;s=gt_sim.LubeOilPressure
    bearing_temperature_23: ns=2;s=gt_sim.BearingT23
    bearing_temperature_thrust: ns=2;s=gt_sim.BearingTThrust
    excitation_active: ns=2;s=gt_sim.ExcitationActive
  write:
    fuel_offset: ns=2;s=gt_sim.Gt.FuelOffset
    vigv_offset: ns=2;s=gt_sim.Gt.VigvOffset
    heartbeat: ns=2;s=gt_sim.Gt.Heartbeat
    active: ns=2;s=gt_sim.Gt.Active
  echo:
    fuel_offset: ns=2;s=gt_sim.Gt.FuelOffsetApplied
    vigv_offset: ns=2;s=gt_sim.Gt.VigvOffsetApplied
  permissive: ns=2;s=gt_sim.Gt.Permissive
  limits:
    fuel_offset_pct: 5.0
    vigv_offset_deg: 5.0
    fuel_rate_pct_per_s: 20.0
    vigv_rate_deg_per_s: 20.0
  heartbeat_timeout_s: 1.0
  export:
    verdict: ns=2;s=gt_sim.Gt.ValveVerdict
    max_abs_dpsi: ns=2;s=gt_sim.Gt.ValveMaxDpsi
    location_pct: ns=2;s=gt_sim.Gt.ValveLocationPct
    band: ns=2;s=gt_sim.Gt.ValveBand
    mode: ns=2;s=gt_sim.Gt.Mode
    message: ns=2;s=gt_sim.Gt.ValveMessage
    alarm_source: ns=2;s=gt_sim.Gt
  sim_time: ns=2;s=gt_sim.SimTime
