"""A valve judged across outer-loop redesigns: the reference carried over by chained differences
(`bridge_baseline`, `BaselineSet`, `rejudge`) on gt_sim windows with the outer loop ACTIVE.

gt_control redesigns its outer loop whenever ident publishes a refitted plant, and each design changes the
plant seen from the valve, so a window is never compared with a baseline of another design. Measured here: the
cross-design comparison is biased by 0.0022-0.0026 in max |dPsi| on a healthy valve (a systematic offset, the
same on every window; 0.01-0.015 with the joint-gain robustness rule's more aggressive designs), the carried
reference removes it, and a contamination under the new design is found."""
from __future__ import annotations

import outer_sim
import numpy as np
import pytest
from outer_sim import CFG
from outer_sim import sim_loop as _loop

from gt_control.design import design_outer_loop
from gt_ident.hammerstein.model import IdentificationError
from gt_ident.hammerstein.valve_health import ValveBaseline, bridge_baseline, compare
from gt_ident.online.pipeline import BaselineSet, Verdict, baseline_from, bridge_from, refit, rejudge

DT = outer_sim.DT


def _run(design, seed, baselines, scale=None):
    w, paths, share = outer_sim.closed_loop_window(design, seed=seed, scale=scale)
    assert share == 1.0
    return refit(w, DT, _loop(), CFG, baselines, outer=paths)


@pytest.fixture(scope="module")
def chain():
    """Baseline and one healthy window under design A; the first window under design B (a design on a plant
    refitted from another 5.4 experiment, as after a redesign) and its carried reference."""
    a = outer_sim.design_at_signal_rate()
    b = design_outer_loop(list(outer_sim.family_points(seed=2)), 0.6)
    res = _run(a, 30, None)
    root = baseline_from(res, 0.02, _loop())
    prev = _run(a, 31, BaselineSet(root))
    first = _run(b, 41, BaselineSet(root))
    return a, b, root, prev, first, bridge_from(prev, first, 0.02, _loop())


def test_a_window_of_another_design_is_not_compared_with_the_root(chain):
    _, _, root, prev, first, _ = chain
    assert prev.verdict is Verdict.HEALTHY and prev.outer_loop == root.outer_loop, prev.reason
    assert first.verdict is Verdict.INVALID and first.fit is not None, first.reason
    assert first.outer_loop and first.outer_loop != root.outer_loop
    assert "set a baseline under this condition" in first.reason


def test_the_carried_reference_continues_the_previous_comparison(chain):
    _, _, root, prev, first, bridged = chain
    assert bridged.outer_loop == first.outer_loop and bridged.bridged_from == root.outer_loop
    again = rejudge(first, bridged, _loop(), CFG)
    assert again.verdict is Verdict.HEALTHY, again.reason
    assert "carried over from the outer loop ACTIVE" in again.reason
    # on the new window's own grid its dPsi is the previous window's dPsi again (interpolated onto its cells)
    mid = again.health.v
    inside = (mid >= prev.health.v[0]) & (mid <= prev.health.v[-1])
    assert inside.sum() > 50
    expect = np.interp(mid[inside], prev.health.v, prev.health.delta_psi)
    assert np.max(np.abs(again.health.delta_psi[inside] - expect)) < 1e-9
    # the band grew by what was carried: the previous comparison's uncertainty joins it
    assert np.all(again.health.std[inside] >= np.interp(mid[inside], prev.health.v, prev.health.std) - 1e-12)


def test_healthy_windows_of_the_new_design_stay_healthy_where_the_naive_comparison_is_biased(chain):
    _, b, root, _, _, bridged = chain
    carried = BaselineSet(root, (bridged,))
    judged, naive = [], []
    for seed in (42, 43, 44, 45):
        r = _run(b, seed, carried)
        assert r.verdict is Verdict.HEALTHY, r.reason
        judged.append(r.health.max_abs)
        naive.append(compare(r.fit.model, root, covariance=r.fit.covariance).max_abs)
    # the cross-design bias is systematic (measured 0.0022-0.0026 on every window); the carried reference
    # removes it
    assert min(naive) > 0.0018 and np.ptp(naive) < 0.001, naive
    assert max(judged) < 0.5 * min(naive), (judged, naive)


def test_contamination_under_the_new_design_is_a_fault(chain):
    _, b, root, _, _, bridged = chain
    r = _run(b, 53, BaselineSet(root, (bridged,)), scale=1.0)
    assert r.verdict is Verdict.FAULT, r.reason
    assert "carried over" in r.reason


def test_a_bridge_keeps_a_fault_that_grew_under_the_old_design(chain):
    """Chained differences never reset: the last window of design A already contaminated (FAULT), the next
    design's reference carries that dPsi, so the same contamination under design B is still a FAULT."""
    a, b, root, _, _, _ = chain
    bad_a = _run(a, 53, BaselineSet(root), scale=1.0)
    assert bad_a.verdict is Verdict.FAULT, bad_a.reason
    first_b = _run(b, 54, BaselineSet(root), scale=1.0)
    assert first_b.fit is not None, first_b.reason
    bridged = bridge_from(bad_a, first_b, 0.02, _loop())
    assert bridged.carried_max >= 0.02
    later = _run(b, 55, BaselineSet(root, (bridged,)), scale=1.0)
    assert later.verdict is Verdict.FAULT, later.reason
    # a fresh baseline taken under design B instead (a reset) would call the same contaminated valve healthy
    reset = _run(b, 55, baseline_from(first_b, 0.02, _loop()), scale=1.0)
    assert reset.verdict is Verdict.HEALTHY, reset.reason


def test_bridge_refusals_and_file_round_trip(chain, tmp_path):
    _, _, root, prev, first, bridged = chain
    with pytest.raises(IdentificationError, match="covariance"):
        bridge_baseline(first.fit.model, prev.health, covariance=None)
    far = prev.health.__class__(**{**prev.health.__dict__, "v": prev.health.v + 10.0})
    with pytest.raises(IdentificationError, match="does not overlap"):
        bridge_baseline(first.fit.model, far, covariance=first.fit.covariance)
    with pytest.raises(IdentificationError, match="was not compared"):
        bridge_from(first, first, 0.02, _loop())
    back = ValveBaseline.load(bridged.save(tmp_path / "b.json"))
    assert back.bridged_from == bridged.bridged_from and back.carried_max == pytest.approx(bridged.carried_max)
    assert np.array_equal(back.psi, bridged.psi) and back.psi_factor.shape == bridged.psi_factor.shape
    assert BaselineSet(root, (bridged,)).for_condition(first.outer_loop) is bridged
    assert BaselineSet(root, (bridged,)).for_condition("K_o:unknown") is root


def test_carried_references_on_disk_survive_a_restart_and_hostile_files_are_refused(chain, tmp_path):
    from gt_ident.online.baseline import (MAX_BRIDGES, bridges_dir, load_bridges, load_judged, save_bridge,
                                          save_judged)

    _, _, root, prev, first, bridged = chain
    folder = bridges_dir(tmp_path / "baseline.json")
    assert folder.name == "baseline.json.bridges"
    path = save_bridge(folder, bridged)
    assert path.parent == folder and path.name == bridged.outer_loop.replace(":", "_") + ".json"
    save_judged(folder, prev)
    # hostile neighbours: a symlink, a file holding another condition, a corrupt one, an unrelated name
    (folder / "K_o_0123456789ab.json").symlink_to(path)
    (folder / "K_o_aaaaaaaaaaaa.json").write_text(path.read_text())
    (folder / "K_o_bbbbbbbbbbbb.json").write_text("{not json")
    (folder / "notes.txt").write_text("ignored")
    got, refused = load_bridges(folder)
    assert list(got) == [bridged.outer_loop]
    assert len(refused) == 3, refused
    assert np.array_equal(got[bridged.outer_loop].psi, bridged.psi)
    # the restarted node carries from the saved last judged window exactly as from the live one
    back = load_judged(folder)
    assert back is not None and back.outer_loop == prev.outer_loop and back.end == prev.end
    again = bridge_from(back, first, 0.02, _loop())
    assert np.allclose(again.psi, bridged.psi) and np.allclose(again.psi_factor, bridged.psi_factor)
    (folder / "last_judged.json").write_text('{"v": [0, 1], "delta_psi": [NaN, 0], "std": [0, 0]}')
    assert load_judged(folder) is None
    assert MAX_BRIDGES >= 8


def test_a_reference_carried_to_bypass_windows_is_saved_as_bypass(chain, tmp_path):
    """Windows without the outer loop ACTIVE (control dead, FALLBACK) after an ACTIVE baseline: their carried
    reference is the condition "" and goes to bypass.json."""
    import dataclasses

    from gt_ident.online.baseline import load_bridges, save_bridge

    bridged = chain[5]
    bypass = dataclasses.replace(bridged, outer_loop="")
    assert save_bridge(tmp_path, bypass).name == "bypass.json"
    got, refused = load_bridges(tmp_path)
    assert list(got) == [""] and not refused


def test_a_deposit_growing_after_a_bridge_reads_as_under_the_old_design(chain):
    """Half the (3.38) deposit under design A at the bridge, the whole deposit later under design B: the carried
    reference keeps design A's scale (fitted k ~0.80 over the fouled valve, ~1 over a healthy one), so the later
    window reads what design A's own comparison of the same valve reads (measured 0.0355 against 0.0363; with
    the fouled first window's unit slope as the scale it would read ~1/k = 1.25 times that)."""
    a, b, root, _, _, healthy_bridge = chain
    assert healthy_bridge.carried_scale == pytest.approx(1.0, abs=0.02)
    bad_a = _run(a, 53, BaselineSet(root), scale=0.5)
    first_b = _run(b, 54, BaselineSet(root), scale=0.5)
    bridged = bridge_from(bad_a, first_b, 0.02, _loop())
    assert 0.7 < bridged.carried_scale < 0.9
    later = _run(b, 55, BaselineSet(root, (bridged,)), scale=1.0)
    same = _run(a, 55, BaselineSet(root), scale=1.0)
    assert later.verdict is Verdict.FAULT and same.verdict is Verdict.FAULT, (later.reason, same.reason)
    assert later.health.max_abs == pytest.approx(same.health.max_abs, rel=0.08)
    assert f"scale {bridged.carried_scale:.3f}" in later.reason


def test_a_reference_is_not_carried_across_a_long_gap_and_the_reason_says_the_valve_is_unwatched(chain):
    from gt_ident.online.pipeline import carry_refusal

    import dataclasses

    _, _, _, prev, first, _ = chain
    first = dataclasses.replace(first, start=prev.end + 12000, end=prev.end + 12000 + first.end - first.start)
    gap_s = 12000 * DT
    assert carry_refusal(prev, first, DT, gap_s + 1.0) == ""
    why = carry_refusal(prev, first, DT, gap_s - 1.0)
    assert f"ended {gap_s:.0f} s before" in why and "not monitored under this condition" in why
    assert "not monitored" in carry_refusal(prev, first, DT, 0.0)          # 0: never carry
    assert "no window judged" in carry_refusal(None, first, DT, 1e9)
