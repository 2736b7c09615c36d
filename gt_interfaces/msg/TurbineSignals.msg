# One sample of the measured turbine signals (gt_sim, or a real unit's data acquisition).
# header.stamp is the (simulated) sample time; header.frame_id names the unit.
std_msgs/Header header
# Consecutive sample counter. A jump is a segment break: never interpolate across it.
uint64 sample_index
# Sample period [s] of this stream.
float64 sample_period_s
# Omega-bar: measured load / maximum load [-], 0..1.
float64 load_fraction
# N_GP: gas-producer (single) shaft speed [% of rated].
float64 n_gp_pct
# Speed reference actually applied, including the excitation r_e [% of rated]: the set point is
# speed_ref_pct - Excitation.r_e_pct (a unit logging only the set point declares so in its profile).
float64 speed_ref_pct
# T5: exhaust (power-turbine inlet) temperature, thermocouple reading [K].
float64 t5_k
# T5 reference of the temperature controller C22 [K].
float64 t5_ref_k
# P2: compressor discharge pressure [kPa].
float64 p2_kpa
# u: fuel valve command (output of C11 + excitation + outer loop) [% of valve span].
float64 fuel_demand_pct
# VIGV command (output of C22 or schedule + excitation + outer loop) [deg].
float64 vigv_cmd_deg
# Omega: generator load power [MW].
float64 load_power_mw
# P_L: lube-oil supply pressure [kPa].
float64 lube_oil_pressure_kpa
# T_BRG23: bearing 2/3 metal temperature [K].
float64 t_brg23_k
# T_GPTHRUST: gas-producer thrust bearing temperature [K].
float64 t_gpthrust_k
