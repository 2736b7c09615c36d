# The outer-loop controller gt_control is running (dissertation 5.3), published on /gt/control/controller
# (reliable, transient-local) whenever it (re)designs or switches schedule point, so that the valve monitor
# (chapter 3) can put its fuel path inside the known loop: while ACTIVE, unsaturated and not rate limited,
#   fuel_pct(answer to sample k) = fuel_gain * (c x_k + d y_g(k)),  x_{k+1} = A x_k + b y_g(k),
#   y_g(k) = (speed(k) - y_bar) / w_y     (speed = the unit profile's speed role, % rated)
# and the command answering sample k is applied at sample k + 1.
std_msgs/Header header
# Increments at every new design; point_id at every schedule point taken (both from 1).
uint32 design_id
uint32 point_id
# First sample index whose answer comes from this controller (design and schedule point).
uint64 sample_index
# Controller sample period [s] and signal samples per controller step (1 = at the signals' rate;
# > 1: the command is held between steps, not an LTI filter of the speed at the signal rate).
float64 dt
uint32 hold_factor
# The SISO state space of the fuel row from the scaled speed: A (n_x * n_x, row major), b, c (n_x), d.
uint32 n_x
float64[] a
float64[] b
float64[] c
float64 d
# Scaling of the speed (5.5) and the fuel gain sigma_fuel / w_u,fuel (5.29) at this schedule point.
float64 y_bar
float64 w_y
float64 fuel_gain
float64 load_fraction
# Limits on the fuel command: saturation [% span] and rate [% span / s].
float64 u_min
float64 u_max
float64 rate_max
# Limits on the additive VIGV command: saturation [deg] and rate [deg / s] (inf: no VIGV row; all three 0:
# not published, e.g. an older bag). While the VIGV command sits at a limit the plant seen from the valve
# is not the one of the ACTIVE design (the VIGV also feeds the speed back): the valve is not judged there.
float64 vigv_min
float64 vigv_max
float64 vigv_rate_max
# The VIGV row's gain sigma_VIGV / w_u,VIGV [deg per unit of the controller's VIGV output] at this schedule
# point, after the VIGV authority guard (0: not published). The plant seen from the valve depends on it, so
# it is part of the condition a valve baseline belongs to.
float64 vigv_gain
