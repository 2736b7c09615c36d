# Fuel-valve health from the Hammerstein nonlinearity against the healthy baseline (3.6.4).
uint8 VERDICT_HEALTHY=0
uint8 VERDICT_FAULT=1
uint8 VERDICT_NO_BASELINE=2
uint8 VERDICT_INVALID=3
std_msgs/Header header
uint64 window_start
uint64 window_end
# Cell midpoints of the evaluation grid (R - 1 cells of R points, R > M) on the effective flow
# area w = f0(u) [normalised flow area, 0..1], and the valve position u = f0^-1(v) of each
# [% of valve span] (NaN where the nominal valve map was not available).
float64[] v
float64[] u
# Delta-Psi(v) = Psi_2(v) - Psi_1(v) per cell, the local trapezoid of delta_2 - delta_1 over a
# normalised spacing [normalised flow area]; ~ -Delta_f(f0^-1(v)) for a fouled valve.
float64[] delta_psi
# Half-width of the pointwise confidence band of Delta-Psi at `confidence` (0..1), from both
# fits' parameter covariances [normalised flow area]; for the plot (the verdict uses the simultaneous band).
float64[] band
float64 confidence
# max |Delta-Psi| over the excited range, where it is (flow area and valve position [%]), and
# the threshold tau [normalised flow area].
float64 max_abs_delta_psi
float64 argmax_v
float64 argmax_u
float64 tau
# Smallest |Delta-Psi| this window could flag: min over the judged cells of max(tau, c s(v)), c s(v) the
# half-width of the simultaneous band (c: the `confidence` quantile of max |Delta-Psi / s| over the judged
# cells, s = band / z); NaN if no cell is judged [normalised flow area]. Judged cells: at least 10 % of the
# window's data on either side (gt_ident.hammerstein.valve_health).
float64 min_detectable
# max |Delta-Psi| >= tau (over every cell); Delta-Psi outside the simultaneous band at some judged cell (a
# healthy valve: in a share 1 - confidence of windows). FAULT iff both at the same judged v.
bool exceeds_tau
bool significant
# The window's LM: converged by (3.37), iterations, validation fit [%] (NaN if not validated).
bool converged
uint32 iterations
float64 fit_pct
# Verdict (VERDICT_*) and the reason in words.
uint8 verdict
string reason
# Trend of max |Delta-Psi| over the judged windows (HEALTHY or FAULT) since the baseline or the last
# detected cleaning (the segment), and when it crosses tau (gt_ident.online.prognosis). The same for every
# window until the next judged one (an INVALID window carries the last trend). trend_status: "too_few",
# "no_trend", "crossed" or "forecast" ("" when no trend is computed: no judged window under this baseline
# yet); trend_reason says why in words.
string trend_status
string trend_reason
# Slope of the trend at the last judged window and its standard error [normalised flow area per day].
float64 trend_rate_per_day
float64 trend_rate_se_per_day
# When the trend's mean crosses tau [s, the epoch of header.stamp] ("crossed": when it did; NaN if none),
# and the interval at trend_level (0..1) [s] (crossing_upper inf: unbounded; NaN without a forecast).
float64 crossing_time
float64 crossing_lower
float64 crossing_upper
float64 trend_level
# Judged windows in the segment's trend, and the segment's start [s] (NaN without a judged window).
uint32 trend_windows
float64 trend_start
# Crossing time of the trend of Delta-Psi at the located cell (where the newest window has its max) [s]
# (NaN if none).
float64 located_crossing_time
# The trend's confidence band at trend_level for drawing, from trend_start on: times [s], mean, lower and
# upper [normalised flow area] (empty without a fitted trend).
float64[] forecast_t
float64[] forecast_mean
float64[] forecast_lower
float64[] forecast_upper
# The segment's judged windows: time [s] and max |Delta-Psi| [normalised flow area].
float64[] history_t
float64[] history_max_abs
