# gt_ident parameters.
/**:
  ros__parameters:
    window_length: 8192
    window_hop: 4096
