# gt_control parameters. The unit's profile says which fields hold speed and load, the load bins and the
# outer loop's design period (README "Unit profiles"); gt_sim = the simulator's shipped profile.
/**:
  ros__parameters:
    unit_profile: gt_sim
    outer_loop_period_s: 0.0     # 0 = the profile's models.outer_loop_period_s (gt_sim: 0.1 s, a command per sample)
    enabled: false
    nominal_load_fraction: 0.6
    nominal_from_family: true    # the design plant of lowest family cost J (false: nominal_load_fraction's, as in 5.3)
    model_file: ""
