# Identification excitation actually injected at this sample (zeros when off).
std_msgs/Header header
# Sample index of the TurbineSignals sample this excitation belongs to.
uint64 sample_index
# True while an identification experiment is running.
bool active
# r_e: additive excitation on the speed reference [% of rated speed].
float64 r_e_pct
# u_e1: additive excitation on the fuel command (C11 output) [% of valve span].
float64 u_e1_pct
# u_e2: additive excitation on the VIGV command (C22 output) [deg].
float64 u_e2_deg
# Omega_d: additive load disturbance [MW].
float64 omega_d_mw
