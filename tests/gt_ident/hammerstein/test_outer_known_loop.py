"""Valve health judged while the outer loop is ACTIVE: its fuel path inside the known loop (3.4), (3.11).

Synthetic part: an independent per-sample closed loop (plant, PI speed controller, outer controller with
the one-sample handshake, started mid-run) is reproduced exactly by the predictor with K on r, K_tot = K - H
on y and u_add = H (s0 - y_bar); every way the outer loop stops being that LTI filter gives INVALID with its
reason. gt_sim part: 10 Hz closed loop with gt_control's supervisor + runtime ACTIVE at the signals' rate
on a COBRA family identified at 0.1 s: healthy windows are HEALTHY, a contaminated valve is a FAULT, and
the naive treatment (the outer-loop fuel as a known input, the bias the stopgap hid) is measurably worse.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import outer_sim
import pytest
from test_hammerstein import DT, LOOP, pi_loop

from gt_control.design import design_outer_loop
from gt_ident.hammerstein.fit import fit_hammerstein
from gt_ident.hammerstein.model import ClosedLoopData, IdentificationError, init_length, simulate
from gt_ident.hammerstein.outer_loop import (MAX_VIGV_LIMITED_SHARE, OuterFuelPath, combined_loop, lti_violation,
                                            vigv_limited_share)
from gt_ident.hammerstein.valve_health import compare
from gt_ident.online.pipeline import (EXCITATION_COLUMNS, OUTER_MODE_COLUMN, SIGNAL_COLUMNS, Verdict, baseline_from,
                                      refit, window_data, window_model_inputs)
from gt_ident.windows import Window

S0 = 100.0            # speed set point [%]
PATH = OuterFuelPath(a=np.array([[0.9, 0.0], [0.1, 0.5]]), b=np.array([1.0, 0.0]), c=np.array([-0.05, 0.03]),
                     d=-0.02, y_bar=S0 + 1.0, w_y=2.0, gain=0.5, dt=DT, u_min=-5.0, u_max=5.0, rate_max=50.0)
COLUMNS = SIGNAL_COLUMNS + EXCITATION_COLUMNS + (OUTER_MODE_COLUMN,)


def explicit_loop(model, path: OuterFuelPath, n: int, seed: int, noise: float = 0.0, start: int = 500):
    """Independent per-sample closed loop: y = G delta(f0(u)), u = u_bar + PI(e) + u_o, and the outer loop
    x+ = A x + b y_g, u_o(t+1) = g (c x + d y_g(t)) on the *measured* speed; the window starts at ``start``."""
    x = np.zeros(path.b.size)

    def outer(ym_t: float) -> float:
        nonlocal x
        yg = (S0 + ym_t - path.y_bar) / path.w_y
        uo_next = path.gain * (path.c @ x + path.d * yg)
        x = path.a @ x + path.b * yg
        return uo_next

    r, y, ym, u, uo = pi_loop(model, n, seed, noise, outer)
    s = slice(start, n)
    data = np.column_stack([S0 + ym, S0 + r, u, np.full(n, 0.7), r, np.zeros(n), uo, np.ones(n)])[s]
    return Window(start=start, columns=COLUMNS, data=data), y[s]


@pytest.fixture(scope="module")
def clean(truth):
    return explicit_loop(truth, PATH, 2500, seed=3)


def test_outer_loop_really_acts_in_the_synthetic_loop(clean):
    w, _ = clean
    assert np.ptp(w["outer_fuel"]) > 0.05 and np.max(np.abs(w["outer_fuel"])) < PATH.u_max


def test_combined_loop_reproduces_the_explicit_closed_loop(truth, clean):
    """Noise-free: the predictor with K_tot and the extra known input, pinned to the first measured samples,
    gives the explicit loop's output; with K alone it does not."""
    w, y_true = clean
    data, loop, path = window_model_inputs(w, DT, LOOP, [PATH])
    assert path is PATH and loop.strictly_proper
    n0 = init_length(loop, truth)
    tr = simulate(truth, loop, data.r, data.u_add, u0=data.u0, init=data.initial_samples(n0))
    assert tr.ok and np.max(np.abs(tr.y - y_true)) < 1e-7 * (1 + np.max(np.abs(y_true)))
    assert np.std(y_true) > 0.05
    # the fuel the predictor feeds the valve is the recorded one (u_hat = u0 + v + u_add)
    assert np.max(np.abs(tr.u - w["fuel_demand"])) < 1e-7
    # the outer loop ignored (K alone, its fuel in neither the loop nor u_add) mispredicts
    plain = ClosedLoopData(r=data.r, y=data.y, u=data.u, dt=DT, u_add=np.zeros(data.N))
    n1 = init_length(LOOP, truth)
    off = simulate(truth, LOOP, plain.r, plain.u_add, u0=plain.u0, init=plain.initial_samples(n1))
    assert np.max(np.abs(off.y - y_true)) > 1e-3     # (4 orders above the exact prediction)


def test_combined_loop_algebra(truth):
    """On r: K; on y: K_tot = K - H, by frequency response, H from the state space by its own formula."""
    tot = combined_loop(LOOP, PATH)
    zs = np.exp(1j * np.linspace(0.01, 3.0, 7))
    ev = lambda num, den, z: np.polyval(num[::-1], 1 / z) / np.polyval(den[::-1], 1 / z)  # noqa: E731
    for z in zs:
        k_o = PATH.c @ np.linalg.solve(z * np.eye(2) - PATH.a, PATH.b) + PATH.d
        h = PATH.gain / PATH.w_y * k_o / z
        k = ev(LOOP.num, LOOP.den, z)
        assert abs(ev(tot.num, tot.den, z) - (k - h)) < 1e-10
        assert abs(ev(tot.num_r, tot.den, z) - k) < 1e-10


def _with(w: Window, **cols) -> Window:
    data = w.data.copy()
    for name, v in cols.items():
        data[:, w.columns.index(name)] = v
    return Window(w.start, w.columns, data)


def _reason(w: Window, paths, dt: float = DT) -> str:
    with pytest.raises(IdentificationError) as exc:
        window_model_inputs(w, dt, LOOP, paths)
    return str(exc.value)


def test_each_non_lti_window_is_invalid_with_its_reason(clean):
    w, _ = clean
    fuel = w["outer_fuel"]
    top = 0.9 * np.max(np.abs(fuel))
    assert "saturated" in _reason(w, [dataclasses.replace(PATH, u_min=-top, u_max=top)])
    assert "rate limited" in _reason(w, [dataclasses.replace(PATH, rate_max=0.5 * np.max(np.abs(np.diff(fuel))) / DT)])
    held = fuel.copy()
    held[700] = held[699]                                     # one lost command, held by the plant
    assert "does not follow" in _reason(_with(w, outer_fuel=held), [PATH])
    other = dataclasses.replace(PATH, gain=0.45)              # another controller than the one published
    assert "does not follow" in _reason(w, [other])
    mid = dataclasses.replace(PATH, sample_index=w.start + 900, point_id=2)
    assert "switched at sample" in _reason(w, [PATH, mid])
    mode = np.ones(w.data.shape[0])
    mode[1200:] = 0.0
    assert "mode changed" in _reason(_with(w, outer_mode=mode), [PATH])
    assert "unknown" in _reason(w, [])
    assert "holds its command" in _reason(w, [dataclasses.replace(PATH, hold_factor=2)])
    assert "runs at 0.1 s, the signals at 0.2 s" in _reason(w, [PATH], dt=2 * DT)
    # no mode column (e.g. an export): the stopgap's reason stays
    bare = Window(w.start, w.columns[:-1], w.data[:, :-1])
    assert "outer loop ACTIVE in this window" in _reason(bare, [PATH])


def test_bypass_ramp_is_a_known_input(clean):
    w, _ = clean
    data, loop, path = window_model_inputs(_with(w, outer_mode=np.zeros(w.data.shape[0])), DT, LOOP, [PATH])
    assert loop is LOOP and path is None and np.allclose(data.u_add, w["outer_fuel"])


@pytest.mark.parametrize("bad", [dict(a=np.full((2, 2), np.nan)), dict(b=np.ones(3)), dict(w_y=0.0),
                                 dict(dt=-0.1), dict(u_max=-1.0), dict(a=np.diag([1.5, 0.2]))])
def test_malformed_controller_is_refused(bad):
    with pytest.raises(IdentificationError, match="outer-loop controller"):
        dataclasses.replace(PATH, **bad)


def test_lti_check_on_the_explicit_loop_passes(clean):
    w, _ = clean
    assert lti_violation(PATH, w["n_gp"], w["outer_fuel"], DT, w.start) == ""


VPATH = dataclasses.replace(PATH, vigv_min=-2.0, vigv_max=2.0, vigv_rate_max=10.0)


def _vigv_reason(w: Window, vigv: np.ndarray, path: OuterFuelPath = VPATH) -> str:
    return lti_violation(path, w["n_gp"], w["outer_fuel"], DT, w.start, vigv=vigv)


def test_vigv_row_at_its_limits_for_much_of_the_window_is_a_violation(clean):
    w, _ = clean
    n = w.data.shape[0]
    t = np.arange(n)
    inside = 1.5 * np.sin(2 * np.pi * t / 400.0)             # |v| <= 1.5 deg, steps <= 0.024 deg < 1 deg/step
    assert _vigv_reason(w, inside) == ""
    few = inside.copy()
    few[100:100 + int(0.05 * n)] = 2.0                         # 5 % of the samples at the limit: still judged
    assert _vigv_reason(w, few) == ""
    sat = inside.copy()
    sat[300:300 + int(0.2 * n)] = -2.0                         # 20 %: not judged, with the share and the first sample
    why = _vigv_reason(w, sat)
    assert "VIGV command at its limits" in why and "at 20." in why and f"sample {w.start + 300}" in why, why
    fast = inside + np.where(t % 4 < 2, 0.6, -0.6)             # 1.2 deg steps > 10 deg/s x 0.1 s, every other sample
    assert "VIGV command at its limits" in _vigv_reason(w, np.clip(fast, -1.9, 1.9))
    assert share_close(vigv_limited_share(VPATH, sat, DT)[0], 0.2)
    nan = inside.copy()
    nan[5] = np.nan
    assert "not finite" in _vigv_reason(w, nan)
    # the window's other checks come first: a saturated fuel command says so
    top = 0.9 * np.max(np.abs(w["outer_fuel"]))
    assert "fuel saturated" in _vigv_reason(w, sat, dataclasses.replace(VPATH, u_min=-top, u_max=top))


def share_close(x: float, want: float) -> bool:
    return abs(x - want) < 2e-3


def test_vigv_limits_not_published_are_not_checked_and_bad_ones_refused(clean):
    w, _ = clean
    old = dataclasses.replace(PATH, vigv_min=0.0, vigv_max=0.0, vigv_rate_max=0.0)   # an older OuterController
    assert not old.vigv_limits_known and PATH.vigv_limits_known is False
    assert _vigv_reason(w, np.full(w.data.shape[0], 9.0), old) == ""
    assert dataclasses.replace(PATH, vigv_min=-np.inf, vigv_max=np.inf, vigv_rate_max=np.inf).vigv_limits_known
    for bad in (dict(vigv_min=1.0, vigv_max=2.0, vigv_rate_max=1.0), dict(vigv_min=-1.0, vigv_max=1.0, vigv_rate_max=0.0),
                dict(vigv_min=-1.0, vigv_max=1.0), dict(vigv_min="x", vigv_max=1.0, vigv_rate_max=1.0)):
        with pytest.raises(IdentificationError, match="VIGV limit"):
            dataclasses.replace(PATH, **bad)


# ------------------------------------------------------------------------------ gt_sim, 10 Hz, ACTIVE
SEEDS = tuple(range(31, 41))


CFG = outer_sim.CFG
_loop = outer_sim.sim_loop


@pytest.fixture(scope="module")
def design():
    return outer_sim.design_at_signal_rate()


@pytest.fixture(scope="module")
def baseline(design):
    w, paths, share = outer_sim.closed_loop_window(design, seed=30)
    assert share == 1.0
    res = refit(w, outer_sim.DT, _loop(), CFG, None, outer=paths)
    assert res.verdict is Verdict.NO_BASELINE, res.reason
    return baseline_from(res, 0.02, _loop())


@pytest.fixture(scope="module")
def healthy(design):
    return [outer_sim.closed_loop_window(design, seed=s) for s in SEEDS]


@pytest.fixture(scope="module")
def verdicts(healthy, baseline):
    return [refit(w, outer_sim.DT, _loop(), CFG, baseline, outer=paths) for w, paths, _ in healthy]


def test_healthy_valve_with_the_loop_active_is_healthy(healthy, verdicts):
    assert all(share == 1.0 for _, _, share in healthy)
    assert all(np.ptp(w["outer_fuel"]) > 0.1 for w, _, _ in healthy)    # the outer loop does act
    kinds = [v.verdict for v in verdicts]
    assert Verdict.FAULT not in kinds, [(v.verdict, v.reason) for v in verdicts]
    ok = [v for v in verdicts if v.verdict is Verdict.HEALTHY and v.health.max_abs < v.health.tau]
    assert len(ok) >= 8, [(v.verdict, v.reason) for v in verdicts]
    assert all("inside the known loop" in v.reason for v in ok)
    # the reason says how close the VIGV row came to the refusal: its share of samples at a limit, counted here
    # from the window's VIGV column and the published limits
    for (w, paths, _), v in zip(healthy, verdicts):
        vg, lim = w["outer_vigv"], paths[-1]
        at = (np.abs(vg) >= lim.vigv_max - 1e-9)
        at[1:] |= np.abs(np.diff(vg)) >= lim.vigv_rate_max * outer_sim.DT * (1 - 1e-9)
        assert f"VIGV command at a limit at {100 * at.mean():.1f} % of the samples" in v.reason, v.reason


def _without_vigv(w: Window) -> Window:
    """The window as it was judged before the VIGV row was checked (no outer_vigv column)."""
    keep = [i for i, c in enumerate(w.columns) if c != "outer_vigv"]
    return Window(w.start, tuple(w.columns[i] for i in keep), w.data[:, keep])


def test_vigv_row_saturating_biases_dpsi_and_such_windows_are_not_judged(design, baseline, healthy, verdicts):
    """The VIGV limit at 1 deg instead of 5: the row sits at it for ~49 % of a chapter-3 window (the node's
    defaults: none). Judged anyway (without the check), a healthy valve's max |dPsi| is several times that of
    the default-limit windows (measured 0.0037 against 0.00011-0.0008, median 0.0003; the share and the bias grow
    as the limit falls: 2 deg 16 % 0.0015, 1.5 deg 29 % 0.0025); the pipeline refuses such a window with the share."""
    from gt_control.vigv_guard import VigvGuardConfig

    # the guard off: this is the refusal it exists to avoid
    cfg = dataclasses.replace(outer_sim.SUPERVISOR, u_max=(5.0, 1.0), vigv_guard=VigvGuardConfig(window_s=0.0))
    w, paths, share = outer_sim.closed_loop_window(design, seed=31, cfg=cfg)
    assert share == 1.0 and paths[-1].vigv_max == 1.0
    limited = vigv_limited_share(paths[-1], w["outer_vigv"], outer_sim.DT)[0]
    assert 0.3 < limited < 0.7, limited
    v = refit(w, outer_sim.DT, _loop(), CFG, baseline, outer=paths)
    assert v.verdict is Verdict.INVALID and "VIGV command at its limits" in v.reason, v.reason
    naive = refit(_without_vigv(w), outer_sim.DT, _loop(), CFG, baseline, outer=paths)
    assert naive.health is not None
    usual = [r.health.max_abs for r in verdicts if r.health is not None]
    assert naive.health.max_abs > max(2.5 * max(usual), 5.0 * float(np.median(usual))), (naive.health.max_abs, usual)
    # the node's default limits: no healthy window comes near the bound (measured: none limited with this
    # design; 4.5-6.6 % with the joint-gain robustness rule's designs)
    shares = [vigv_limited_share(p[-1], hw["outer_vigv"], outer_sim.DT)[0] for hw, p, _ in healthy]
    assert max(shares) < 0.5 * MAX_VIGV_LIMITED_SHARE, shares


def test_contaminated_valve_with_the_loop_active_is_a_fault(design, baseline):
    w, paths, share = outer_sim.closed_loop_window(design, seed=53, scale=1.0)
    assert share == 1.0
    v = refit(w, outer_sim.DT, _loop(), CFG, baseline, outer=paths)
    assert v.verdict is Verdict.FAULT, v.reason


@pytest.fixture(scope="module")
def bypass_baseline():
    w, paths, share = outer_sim.closed_loop_window(None, seed=29)
    assert share == 0.0 and not paths
    res = refit(w, outer_sim.DT, _loop(), CFG, None)
    assert res.verdict is Verdict.NO_BASELINE, res.reason
    return baseline_from(res, 0.02, _loop())


def test_active_windows_against_a_bypass_baseline_are_not_judged(healthy, verdicts, bypass_baseline):
    """The false FAULTs of the stopgap's time: a baseline taken in bypass against windows with the loop ACTIVE.
    Compared anyway, both treatments of the outer-loop fuel give a systematic max |dPsi| on a healthy valve (the
    outer loop's VIGV command also feeds the speed back, so the plant seen from the valve differs): measured
    0.0057-0.0060 with this design, 30 % of tau and several times the same-condition comparison (above tau with
    the more aggressive designs of the joint-gain robustness rule), the naive one (its fuel as a known input, K
    alone) about the same; the pipeline refuses the comparison with the reason."""
    w, paths, _ = healthy[0]
    v = refit(w, outer_sim.DT, _loop(), CFG, bypass_baseline, outer=paths)
    assert v.verdict is Verdict.INVALID and "baseline taken with no outer loop ACTIVE" in v.reason, v.reason
    assert v.fit is not None                                   # the model itself is trusted (and published)
    ours, naive = [], []
    for (w, _, _), r in zip(healthy[:4], verdicts[:4]):
        ours.append(compare(r.fit.model, bypass_baseline, covariance=r.fit.covariance).max_abs)
        data = window_data(w, outer_sim.DT)                    # u_add = u_e1 + outer fuel
        fit = fit_hammerstein(data.split(int(0.75 * data.N))[0], _loop(), CFG)
        naive.append(compare(fit.model, bypass_baseline, covariance=fit.covariance).max_abs)
    assert min(ours) > 0.25 * 0.02 and min(naive) > 0.25 * 0.02, (ours, naive)
    assert np.ptp(ours) < 0.001 and np.ptp(naive) < 0.001, (ours, naive)      # systematic, window after window
    assert max(r.health.max_abs for r in verdicts[:4]) < 0.2 * min(ours)   # same-condition baseline: ~0


def test_saturated_outer_loop_on_gt_sim_is_invalid(design):
    cfg = dataclasses.replace(outer_sim.SUPERVISOR, u_max=(0.05, 5.0))
    w, paths, share = outer_sim.closed_loop_window(design, seed=60, n=2048, cfg=cfg)
    assert share == 1.0
    v = refit(w, outer_sim.DT, _loop(), CFG, None, outer=paths)
    assert v.verdict is Verdict.INVALID and "saturated" in v.reason, v.reason


def test_a_profile_outer_loop_period_off_the_signal_grid_is_refused():
    import yaml

    from gt_unit.profile import ProfileError, parse_profile, shipped_profile_path
    doc = yaml.safe_load(shipped_profile_path("gt_sim").read_text())
    assert doc["models"] == {"cobra_period_s": 0.1, "outer_loop_period_s": 0.1}      # gt_sim: the signals' rate
    doc["models"] = {"cobra_period_s": 0.25, "outer_loop_period_s": 0.25}
    with pytest.raises(ProfileError, match="models.outer_loop_period_s: 0.25 s is not a whole multiple"):
        parse_profile(doc, "test")
    doc["models"] = {"cobra_period_s": 0.2, "outer_loop_period_s": 0.2}
    assert parse_profile(doc, "test").outer_loop_period_s == 0.2


def test_a_design_whose_windows_give_a_high_order_plant_just_unstable_is_still_judged():
    """The known gap of the one-stream test: with the design of some families (here the one identified from
    the seed-1 5.4 experiment, sigma (1.78, 1.35) at 0.7) and the live test's r_e amplitude of 2 %, the
    high-order least-squares plant of every window had a slow pole just outside the circle (1.0022), every
    reduction refused it and no window was judged ("no stable reduced initial model"). Reduced after reflecting
    that pole, the windows are judged: measured HEALTHY 4 of 5 healthy windows, FAULT 4 of 5 contaminated, the
    fifth of each INVALID (its final plant unstable), never a wrong verdict."""
    d = design_outer_loop(list(outer_sim.family_points(seed=1)), 0.6)
    w, paths, _ = outer_sim.closed_loop_window(d, seed=30, n=4096, r_e_amp=2.0)
    first = refit(w, outer_sim.DT, _loop(), CFG, None, outer=paths)
    assert first.verdict is Verdict.NO_BASELINE, first.reason
    assert first.fit.timing["reduction"].endswith("/reflected")
    base = baseline_from(first, 0.02, _loop())
    for scale, right, wrong in ((None, Verdict.HEALTHY, Verdict.FAULT), (1.0, Verdict.FAULT, Verdict.HEALTHY)):
        got = []
        for seed in range(31, 36):
            w, paths, share = outer_sim.closed_loop_window(d, seed=seed, n=4096, r_e_amp=2.0, scale=scale)
            assert share == 1.0
            got.append(refit(w, outer_sim.DT, _loop(), CFG, base, outer=paths))
        kinds = [r.verdict for r in got]
        assert kinds.count(right) >= 4 and wrong not in kinds, [(r.verdict, r.reason[:90]) for r in got]
        assert not any("no stable reduced" in r.reason for r in got)


def test_a_no_baseline_window_is_one_a_baseline_can_be_set_from():
    """A CI run of the one-stream test: the first NO_BASELINE window with the outer loop ACTIVE could not be made a
    baseline (~/set_baseline: "plant is unstable: no finite H2 gain"): its plant lies so close to the circle that
    the models of the band's finite differences (uncertainty.curve_factor) are unstable. Such a window is INVALID
    now, with that reason, as it is once a baseline exists; every NO_BASELINE window gives a baseline. Seeds 32
    (healthy) and 35 (contaminated) are those windows of the seed-1 family's design at r_e 2 % (compared with a
    baseline they were the INVALID ones of the test above)."""
    d = design_outer_loop(list(outer_sim.family_points(seed=1)), 0.6)
    for seed, scale in ((32, None), (33, None), (35, 1.0)):
        w, paths, _ = outer_sim.closed_loop_window(d, seed=seed, n=4096, r_e_amp=2.0, scale=scale)
        r = refit(w, outer_sim.DT, _loop(), CFG, None, outer=paths)
        if seed == 33:
            assert r.verdict is Verdict.NO_BASELINE, r.reason
            assert baseline_from(r, 0.02, _loop()).psi_factor is not None
        else:
            assert r.verdict is Verdict.INVALID and r.fit is None, r.reason
            assert r.reason.startswith("no baseline can be set from this window: plant is unstable"), r.reason
