"""Evaluation beyond the paper: 5 % load steps on the nonlinear gt_sim with the existing
controllers alone, + K_p and + scaled K_p, and the same loops on the identified COBRA plants."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("gt_sim.simulator")
pytest.importorskip("gt_ident.cobra.family")

from gt_bringup import evaluation as ev_mod  # noqa: E402
from gt_control.closed_loop import summarize  # noqa: E402
from gt_control.control_report import evaluate_design  # noqa: E402
from gt_control.design import design_outer_loop  # noqa: E402
from gt_bringup.evaluation import LOADS, evaluate, run_step  # noqa: E402
from gt_control.scaling import ScalingOptions  # noqa: E402
from gt_control.supervisor import Mode  # noqa: E402


@pytest.fixture(scope="module")
def ev():
    return evaluate(seed=0)


def test_scaled_outer_loop_meets_the_goals_on_the_nonlinear_plant(ev):
    assert ev.loads == LOADS
    s = ev.scaled
    assert s.stable_all_loads and s.active_all_enabled
    assert all(r.enabled for r in ev.rows)
    assert s.worst_point_change < -0.1                 # every load, both channels, >= 10 % better
    assert s.speed_peak_reduction_mean >= 0.20 and s.temp_peak_reduction_mean >= 0.31
    for r in ev.rows:
        assert np.all(r.scaled.peak < r.existing.peak) and np.all(r.nominal.peak < r.existing.peak)
        assert np.all(r.scaled.max_command < ev_mod.SUPERVISOR.u_max[0])   # never saturated
    # + K_p alone also helps everywhere, and the scaling buys speed at every load
    assert ev.nominal.stable_all_loads and ev.nominal.worst_point_change < 0
    assert ev.scaled.speed_peak_reduction_mean > ev.nominal.speed_peak_reduction_mean + 0.05


def test_figures_are_consistent_with_the_runs(ev):
    ch = []
    for r in ev.rows:
        assert r.step == (0.05 if r.omega_bar < 0.9 else -0.05)
        for case, run in zip(("existing", "nominal", "scaled"), r.runs):
            after = run.t >= 0
            assert getattr(r, case).peak == pytest.approx(np.abs(run.z[after]).max(axis=0), rel=1e-12)
            # at rest before the step (the outer loop's y_bar is the identified mean, not the trim
            # exactly, so it drifts a little from trim)
            assert np.all(np.abs(run.z[run.t < -1.0]).max(axis=0) < 0.03 * getattr(r, case).peak)
        assert np.abs(r.runs[0].z[r.runs[0].t < 0]).max() == 0.0      # existing controllers: at trim
        assert np.all(r.existing.change == 0) and r.runs[0].commands.size == 0
        assert all(m == Mode.ACTIVE for m in r.runs[2].modes)
        ch.append(r.scaled.peak / r.existing.peak - 1)
    ch = np.array(ch)
    assert ev.scaled.speed_peak_reduction_mean == pytest.approx(-ch[:, 0].mean())
    assert ev.scaled.temp_peak_reduction_mean == pytest.approx(-ch[:, 1].mean())
    assert ev.scaled.worst_point_change == pytest.approx(ch.max())
    # a load step from 0.4 makes the speed drop (error positive) and T5 rise (error negative)
    r = ev.rows[0].runs[0]
    assert r.z[r.t > 0, 0].max() > 0.5 and r.z[r.t > 0, 1].min() < -5


def test_identified_plant_figures(ev):
    ref = summarize(evaluate_design(ev.points, ev.design))
    assert ev.identified == ref
    assert ev.identified.stable_all_loads
    for r in ev.rows:
        assert abs(r.identified.omega_bar - r.omega_bar) < 0.02
        sc, op = r.identified.scaled, r.identified.open
        assert sc.stable and np.all(sc.hinf < op.hinf)              # Fig 5.9: both channels lower
        assert r.hinf_total[2] < r.hinf_total[0]                    # (5.29) beats the existing loop
        assert np.all(np.isfinite(r.hinf_total)) and np.all(r.hinf_total > 0)
    f = ev.figures()
    assert f["stable_all_loads"] is True and set(f["per_load"]) == {f"{v:.2f}" for v in LOADS}
    assert f["identified_speed_peak_reduction_mean"] == round(ref.speed_peak_reduction_mean, 4)


def test_plain_529_sigma_is_flagged_unstable_and_worse(ev):
    """The evaluation must be able to fail: plain (5.29) (no gain margin) oscillates at 0.8 on gt_sim."""
    plain = design_outer_loop(list(ev.points), opts=ScalingOptions(gain_margin=1.0))
    e = evaluate(loads=(0.8,), points=ev.points, design=plain)
    assert not e.scaled.stable_all_loads and not e.rows[0].scaled.stable
    assert e.scaled.worst_point_change > 0
    assert e.rows[0].existing.stable and e.rows[0].nominal.stable


def test_disabled_load_runs_the_existing_controllers(ev):
    d = ev.design
    en = np.array([abs(s.omega_bar - 0.6) > 0.02 for s in d.sigmas])
    sig = tuple(s if e else replace(s, enabled=False, reason="test: disabled", sigma=np.full(2, np.nan))
                for s, e in zip(d.sigmas, en))
    off = replace(d, sigmas=sig, schedule=replace(d.schedule, enabled=en))
    e = evaluate(loads=(0.6,), points=ev.points, design=off)
    r = e.rows[0]
    assert not r.enabled and r.reason == "test: disabled"
    assert np.array_equal(r.scaled.peak, r.existing.peak) and np.all(r.scaled.change == 0)
    assert np.all(r.runs[2].commands == 0) and all(m == Mode.FALLBACK for m in r.runs[2].modes)
    assert r.scaled.stable and e.scaled.stable_all_loads and not r.scaled.active
    assert e.scaled.worst_point_change == 0.0


def test_sensor_noise_changes_peaks_not_verdicts(ev):
    e = evaluate(loads=(0.6,), noise=True, points=ev.points, design=ev.design)
    r, r0 = e.rows[0], ev.rows[2]
    assert e.noise and not np.allclose(r.existing.peak, r0.existing.peak)
    assert np.allclose(r.existing.peak, r0.existing.peak, rtol=0.2)
    assert r.scaled.stable and np.all(r.scaled.change < -0.1)


def test_bad_requests_are_refused(ev):
    with pytest.raises(ValueError):
        evaluate(loads=(), points=ev.points, design=ev.design)
    with pytest.raises(ValueError):
        evaluate(loads=(0.6, float("nan")), points=ev.points, design=ev.design)
    with pytest.raises(ValueError, match="points"):
        evaluate(design=ev.design)
    with pytest.raises(ValueError):
        run_step(float("inf"), None)
    with pytest.raises(ValueError):
        run_step(0.95, None)                                     # outside gt_sim's load range
    with pytest.raises(ValueError, match="refused"):
        run_step(0.6, ev.design, cfg=replace(ev_mod.SUPERVISOR, dt=0.1))   # model dt 0.25 s


def test_report_files_written(ev, tmp_path):
    from gt_bringup.evaluation_report import write_report
    rep = write_report(ev, tmp_path / "rep")
    names = sorted(p.name for p in rep.paths)
    assert names == ["commands_nonlinear.png", "hinf_identified.png", "peaks_identified.png",
                     "peaks_nonlinear.png", "steps_nonlinear.png", "table.md"]
    for p in rep.paths:
        assert p.exists() and p.stat().st_size > 1000
        if p.suffix == ".png":
            assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (tmp_path / "rep" / "table.md").read_text()
    assert table.count("\n| 0.") == 2 * len(LOADS)
    assert f"| nonlinear gt_sim, + scaled K_p | {100 * ev.scaled.speed_peak_reduction_mean:.1f} %" in table
    assert "NO" not in table.split("Identified plants")[0].split("|---|")[-1]
