# gt_ident parameters. The unit is described by its profile (README "Unit profiles"): K(q), f0, which
# field holds which signal, sample periods, load bins and the identification defaults (window_length /
# window_hop default to the profile's identification.window / hop). gt_sim = the simulator's shipped one.
/**:
  ros__parameters:
    unit_profile: gt_sim
    # One 10 Hz stream for both loops: COBRA (and so the outer loop) at 0.2 s, an integer multiple of the
    # 0.1 s signal period (the chapter's 0.25 s is not: the controller could not hold its output on it).
    cobra_sample_period_s: 0.2
