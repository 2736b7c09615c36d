# Closed-loop Hammerstein model identified on one window (dissertation chapter 3).
std_msgs/Header header
# First and last sample index of the identification window.
uint64 window_start
uint64 window_end
# Orders of G(q) = q^-t_d B(q)/A(q) (3.3) and the input delay [samples].
uint32 n_a
uint32 n_b
uint32 t_d
# A(q) coefficients, leading 1 first [-], length n_a + 1.
float64[] a
# B(q) coefficients [N_GP % per unit flow area], length n_b.
float64[] b
# RBF grid m_1..m_M (3.5) on w [normalised flow area] and common spread sigma [normalised].
float64[] rbf_centers
float64 rbf_sigma
# RBF weights mu (3.2) [normalised flow area].
float64[] mu
# Operating point w-bar where delta(w-bar) = 0 is imposed (3.22) [normalised].
float64 w_bar
# Extra order n_e of the high-order least-squares start (3.5.3) [-].
uint32 n_e
# Final cost V^N (3.21) [%^2] and LM iterations used.
float64 cost
uint32 iterations
bool converged
# Validation fit of the predicted output [%] (100 = perfect), NaN if not validated.
float64 fit_pct
