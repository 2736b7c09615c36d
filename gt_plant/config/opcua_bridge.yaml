# gt_plant opcua_bridge parameters. The unit profile's opcua: section names the endpoint, certificates,
# user (password_file / password_env: never a parameter), tags and limits (README "Connecting a real unit").
/**:
  ros__parameters:
    unit_profile: gt_sim
    connect_timeout_s: 4.0       # one connection attempt or request, wall seconds
    command_max_age_s: 0.0       # 0 = the profile's opcua.heartbeat_timeout_s: an older command is not written
    diagnostics_period_s: 1.0
