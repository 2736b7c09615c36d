# Simulator ground truth. For validation only: never an input to identification.
std_msgs/Header header
# Sample index of the TurbineSignals sample this truth belongs to.
uint64 sample_index
# w: true effective valve flow area f(u) = f0(u) - delta_f(u) [normalised, 0..1].
float64 w
# f0(u): nominal valve map at the command [normalised, 0..1].
float64 f0_u
# delta_f(u): contamination loss of flow area (3.38) [normalised].
float64 delta_f
# True while the contamination fault is switched on.
bool fault_active
# Contamination scale multiplying kappa in (3.38) [-].
float64 fault_scale
