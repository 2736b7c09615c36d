# gt_sim parameters (keys: gt_sim/gt_sim/scenario.py PARAMETER_DEFAULTS, plus the node's own).
/**:
  ros__parameters:
    rate_hz: 10.0
    substeps: 5
    load_fraction: 0.7
    seed: 0
    noise_scale: 1.0
    unit: 0
    real_time_factor: 1.0        # 0 = as fast as possible
    lockstep: false
    lockstep_timeout_s: 1.0
    unit_id: "unit1"
