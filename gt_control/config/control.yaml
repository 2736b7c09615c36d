# gt_control parameters.
/**:
  ros__parameters:
    enabled: false
    nominal_load_fraction: 0.6
    model_file: ""
