# gt_ident parameters. The unit is described by its profile (README "Unit profiles"): K(q), f0, which
# field holds which signal, sample periods, load bins and the identification defaults (window_length /
# window_hop default to the profile's identification.window / hop). gt_sim = the simulator's shipped one.
/**:
  ros__parameters:
    unit_profile: gt_sim
    # One 10 Hz stream for both loops: COBRA (and so the outer loop) at the profile's models.cobra_period_s,
    # the signals' 0.1 s for gt_sim, so that the outer loop is an LTI filter of the speed at the signal rate and
    # the valve monitor can put it in its known loop (README "Valve health while the outer loop is ACTIVE").
    cobra_sample_period_s: 0.0
