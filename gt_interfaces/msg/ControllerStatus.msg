# State of the scaled H2 outer loop (dissertation chapter 5.3).
uint8 MODE_BYPASS=0
uint8 MODE_ACTIVE=1
uint8 MODE_FALLBACK=2
std_msgs/Header header
# Mode (MODE_*) and why.
uint8 mode
string reason
# Whether the operator enabled the outer loop.
bool enabled
# Omega-bar of the design plant, and the measured Omega-bar now [-].
float64 design_load_fraction
float64 load_fraction
# Output scaling sigma(Omega-bar) (5.29) applied now, one per controller output [-].
float64[] sigma
# Closed-loop norms on the scheduled plant: H2 and H-infinity of T_zw [-], NaN if unknown.
float64 h2_norm
float64 hinf_norm
# Outer-loop command sent now: [fuel % span, VIGV deg].
float64[] command
