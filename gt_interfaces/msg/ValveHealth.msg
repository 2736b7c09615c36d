# Fuel-valve health from the Hammerstein nonlinearity against the healthy baseline (3.6.4).
uint8 VERDICT_HEALTHY=0
uint8 VERDICT_FAULT=1
uint8 VERDICT_NO_BASELINE=2
uint8 VERDICT_INVALID=3
std_msgs/Header header
uint64 window_start
uint64 window_end
# Evaluation grid v (R points, R > M) on the valve command [% of valve span].
float64[] v
# Delta-Psi(v) = Psi_2(v) - Psi_1(v) on the grid [normalised flow area x % span].
float64[] delta_psi
# max |Delta-Psi| over the excited range, and the threshold tau [same unit].
float64 max_abs_delta_psi
float64 tau
# Verdict (VERDICT_*) and the reason in words.
uint8 verdict
string reason
