# Identified generalized plant G_l at one operating load (dissertation chapter 5.2),
# in scaled coordinates: eta = [w_g; u_g] -> nu = [z_g; y_g], partition (5.7).
std_msgs/Header header
# Omega-bar of this operating point [-].
float64 load_fraction
# Sample period of the discrete model [s].
float64 dt
# State dimension and partition: n_w disturbances, n_u controls, n_z performance outputs, n_y measurements.
uint32 n_x
uint32 n_w
uint32 n_u
uint32 n_z
uint32 n_y
# State-space matrices, row-major: A (n_x x n_x), B (n_x x (n_w+n_u)), C ((n_z+n_y) x n_x), D ((n_z+n_y) x (n_w+n_u)).
float64[] a
float64[] b
float64[] c
float64[] d
# Operating-point means of the physical inputs [w; u] and outputs [z; y] (5.2), in their physical units.
float64[] input_mean
float64[] output_mean
# Diagonals of the static scalings W_I (inputs) and W_O (outputs) (5.3)-(5.5) [-].
float64[] input_scaling
float64[] output_scaling
# Validation fit per output [%] and whether all eigenvalues lie inside the unit circle.
float64[] fit_pct
bool stable
float64 max_abs_eig
# Identification method (e.g. "cobra") and the lag window [tau_q, tau_r] used.
string method
int32 lag_min
int32 lag_max
