# Additive outer-loop command from gt_control to the turbine's existing controller outputs.
uint8 MODE_BYPASS=0
uint8 MODE_ACTIVE=1
uint8 MODE_FALLBACK=2
std_msgs/Header header
# Sample index of the TurbineSignals sample this command answers (lockstep handshake).
uint64 sample_index
# Additive fuel command, added to the C11 output [% of valve span].
float64 fuel_pct
# Additive VIGV command, added to the C22 output [deg].
float64 vigv_deg
# Controller mode (MODE_*).
uint8 mode
