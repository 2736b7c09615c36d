"""Plausible mistakes and hostile input through the public chapter-3 API: each one raises
IdentificationError with the reason, or is flagged (status / INVALID); nothing escapes as another
exception and no silently wrong model comes back."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_hammerstein import DT, LOOP, generate

from gt_ident.hammerstein import (ClosedLoopData, HammersteinConfig, IdentificationError, KnownLoop, compare,
                                  fit_hammerstein, make_baseline, predict)
from gt_ident.hammerstein import fit as fit_mod
from gt_ident.online import pipeline
from gt_ident.windows import Window


@pytest.fixture(scope="module")
def rec(truth):
    return generate(truth, 4096, seed=21)


@pytest.fixture(scope="module")
def good_fit(rec):
    return fit_hammerstein(rec, LOOP, HammersteinConfig())


def test_absolute_output_is_refused_with_the_hint(rec):
    with pytest.raises(IdentificationError, match="from_measured"):
        fit_hammerstein(dataclasses.replace(rec, y=rec.y + 100.0), LOOP, HammersteinConfig())


def test_moderate_offset_gives_a_warning(rec, caplog):
    d = dataclasses.replace(rec, y=rec.y + 1.5 * np.std(rec.y))
    with caplog.at_level("WARNING"):
        warns = fit_mod._offset_warnings(d)
    assert len(warns) == 1 and warns[0].startswith("y has mean") and "standard deviations" in warns[0]
    assert "y has mean" in caplog.text
    assert not fit_hammerstein(rec, LOOP, HammersteinConfig()).warnings


def test_known_loop_from_something_else_is_refused():
    from gt_ident.hammerstein import known_loop_from_tf
    for bad in (None, 3.0, "tf", [[1.0]]):
        with pytest.raises(IdentificationError):
            known_loop_from_tf(bad, LOOP.f0, LOOP.df0)


def test_absolute_reference_is_refused(rec):
    with pytest.raises(IdentificationError, match="r has mean"):
        fit_hammerstein(dataclasses.replace(rec, r=rec.r + 100.0), LOOP, HammersteinConfig())


def test_from_measured_gives_the_deviation_model(rec, good_fit):
    """Absolute signals as recorded (set point 100 %) through from_measured: the same model."""
    absolute = ClosedLoopData.from_measured(rec.r + 100.0, rec.y + 100.0, rec.u, DT)
    assert abs(absolute.r.max() + absolute.r.min()) < 1e-9 and np.allclose(absolute.r - absolute.y, rec.r - rec.y)
    fit = fit_hammerstein(absolute, LOOP, HammersteinConfig())
    assert fit.converged
    p_abs, p_dev = np.sort_complex(fit.model.poles()), np.sort_complex(good_fit.model.poles())
    assert np.max(np.abs(p_abs - p_dev)) < 5e-3


def test_noise_only_output_is_refused(rec):
    rng = np.random.default_rng(5)
    noise = dataclasses.replace(rec, y=0.01 * rng.standard_normal(rec.N))
    with pytest.raises(IdentificationError, match="does not respond"):
        fit_hammerstein(noise, LOOP, HammersteinConfig())


def test_valve_command_as_fraction_is_refused_with_the_hint(rec):
    frac = dataclasses.replace(rec, u=rec.u / 100.0, u0=None)
    with pytest.raises(IdentificationError, match="fraction"):
        fit_hammerstein(frac, LOOP, HammersteinConfig())


def test_validation_half_of_the_same_experiment_is_predicted(truth, good_fit):
    """predict() accepts samples up to half a grid spacing past the end nodes (the validation half
    of an experiment has a few there), a handful (at most 1 %) up to 1.5 spacings past them, and refuses
    more of those, or one sample further out."""
    val = generate(truth, 4096, seed=22)
    tr = predict(good_fit.model, LOOP, val)
    assert np.mean((val.y - tr.y) ** 2) < 1.3 * 0.01**2
    basis = good_fit.model.basis
    u_max = float(val.u.max())

    def shifted(past: float) -> ClosedLoopData:  # u moved so that max f0(u) = hi + past * spacing
        du = (basis.hi + past * basis.spacing - float(LOOP.f0(np.array([u_max]))[0])) / float(LOOP.df0(np.array([u_max]))[0])
        return dataclasses.replace(val, u=val.u + du, u0=None)

    just_past = shifted(0.2)
    assert float(LOOP.f0(just_past.u).max()) > basis.hi
    predict(good_fit.model, LOOP, just_past)
    with pytest.raises(IdentificationError, match="outside the model grid"):
        predict(good_fit.model, LOOP, dataclasses.replace(val, u=val.u + 40.0, u0=None))

    # f0 inverted by dense tabulation (independent of the check): the command of a flow area
    u_grid = np.linspace(0.0, 100.0, 200_001)
    u_of = lambda w: float(np.interp(w, LOOP.f0(u_grid), u_grid))  # noqa: E731

    def with_samples(k: int, past: float) -> ClosedLoopData:   # k samples at hi + past spacings, evenly spread
        u = val.u.copy()
        u[np.linspace(200, val.N - 1, k).astype(int)] = u_of(basis.hi + past * basis.spacing)
        return dataclasses.replace(val, u=u, u0=None)

    few = with_samples(int(0.01 * val.N), 1.2)                       # 40 of 4096 samples, 1.2 spacings past
    assert np.sum(LOOP.f0(few.u) > basis.hi + 0.5 * basis.spacing) == 40
    assert predict(good_fit.model, LOOP, few).ok
    with pytest.raises(IdentificationError, match=r"outside the model grid.*at most 1 %"):
        predict(good_fit.model, LOOP, with_samples(int(0.02 * val.N), 1.2))   # 81 of them: 2 %
    with pytest.raises(IdentificationError, match="outside the model grid"):
        predict(good_fit.model, LOOP, with_samples(1, 1.6))           # one sample past 1.5 spacings


# ---------------------------------------------------------------- LM status and the online verdict
def test_stall_is_reported_as_a_stall(rec, monkeypatch):
    monkeypatch.setattr(fit_mod, "_lm_step", lambda model, traj, V, lam, *a, **k: (model, traj, V, lam * 10, False))
    fit = fit_hammerstein(rec, LOOP, HammersteinConfig())
    assert fit.status == "stalled" and not fit.converged and fit.iterations == 1


def _window(rec: ClosedLoopData) -> Window:
    cols = pipeline.SIGNAL_COLUMNS + pipeline.EXCITATION_COLUMNS
    # speed_ref includes r_e (TurbineSignals.speed_ref_pct); no outer loop
    data = np.column_stack([rec.y + 100.0, 100.0 + rec.r, rec.u, np.full(rec.N, 0.7), rec.r, rec.u_add,
                            np.zeros(rec.N)])
    return Window(start=0, columns=cols, data=data)


def test_refit_invalid_when_not_converged(truth):
    win = _window(generate(truth, 4096, seed=23))
    res = pipeline.refit(win, DT, LOOP, HammersteinConfig(max_iter=1), None)
    assert res.verdict == pipeline.Verdict.INVALID and res.fit is None
    assert "did not converge" in res.reason and res.status == "max_iter" and res.iterations == 1


def test_refit_invalid_when_validation_fit_is_poor(truth):
    win = _window(generate(truth, 4096, seed=24))
    ok = pipeline.refit(win, DT, LOOP, HammersteinConfig(), None)
    assert ok.verdict == pipeline.Verdict.NO_BASELINE and ok.converged and ok.fit_pct > 50
    bad = pipeline.refit(win, DT, LOOP, HammersteinConfig(), None, min_fit_pct=ok.fit_pct + 1.0)
    assert bad.verdict == pipeline.Verdict.INVALID and "validation fit" in bad.reason


def test_refit_verdicts_with_a_baseline(truth, good_fit):
    base = make_baseline(good_fit.model, covariance=good_fit.covariance, f0=LOOP.f0)
    res = pipeline.refit(_window(generate(truth, 4096, seed=25)), DT, LOOP, HammersteinConfig(), base)
    assert res.verdict == pipeline.Verdict.HEALTHY and res.health is not None
    assert res.health.band_complete and "smallest detectable" in res.reason
    assert np.isfinite(res.health.argmax_u) and f"u = {res.health.argmax_u:.2f} %" in res.reason


# ---------------------------------------------------------------- fuzzing the public API
BAD_VECTORS = [[], [[1.0, 2.0]], [1 + 2j, 0.5], ["a", "b"], [np.nan, 1.0], [1e300, -1e300], None, {"x": 1},
               np.zeros((3, 3)), [np.inf], "text", [True, False], [1e-320, 1.0]]


@pytest.mark.parametrize("num", BAD_VECTORS)
def test_known_loop_fuzz(num):
    for args in ((num, [1.0, -1.0]), ([0.0, 1.0], num)):
        try:
            KnownLoop(num=args[0], den=args[1], f0=LOOP.f0, df0=LOOP.df0)
        except IdentificationError:
            pass


def test_known_loop_rejects_non_callables():
    with pytest.raises(IdentificationError):
        KnownLoop(num=[0.0, 1.0], den=[1.0, -1.0], f0=3.0, df0=None)


#: Cases of the public-API fuzz (the issue's 8000; each is a tiny record or an early refusal).
FUZZ_CASES = 8000
TINY = HammersteinConfig(n_a=1, n_b=0, n_e=0, M=3, max_iter=2, noise_lags=0)  # needs only 200 samples


@pytest.fixture(scope="module")
def tiny_fit(rec):
    return fit_hammerstein(ClosedLoopData(r=rec.r[:400], y=rec.y[:400], u=rec.u[:400], dt=DT), LOOP, TINY)


def _fuzz_vectors(rng, rec, n: int) -> None:
    """Malformed signal vectors into ClosedLoopData / KnownLoop / from_measured."""
    bad = BAD_VECTORS[rng.integers(len(BAD_VECTORS))]
    which = rng.integers(6)
    if which < 4:
        kw = dict(r=rec.r[:n], y=rec.y[:n], u=rec.u[:n], dt=DT, u_add=None)
        kw[["r", "y", "u", "u_add"][which]] = bad
        ClosedLoopData(**kw)
    elif which == 4:
        KnownLoop(num=bad, den=[1.0, -1.0], f0=LOOP.f0, df0=LOOP.df0)
    else:
        ClosedLoopData.from_measured(bad, rec.y[:n] + 100.0, rec.u[:n], DT, r0=[None, np.nan, 1e300][rng.integers(3)])


def _fuzz_fit(rng, rec, n: int) -> None:
    """fit_hammerstein on tiny records: extreme magnitudes with an unchecked valve domain, random
    configurations, random data (noise, spikes, constant stretches, NaN-free but hostile)."""
    kind = rng.integers(3)
    if kind == 0:
        scale = 10.0 ** rng.uniform(-300, 300)
        d = ClosedLoopData(r=rec.r[:n] * scale, y=rec.y[:n] * scale, u=rec.u[:n] * scale, dt=DT)
        fit_hammerstein(d, LOOP, dataclasses.replace(TINY, u_range=None))
    elif kind == 1:
        kw = dict(n_a=rng.integers(-1, 3), n_b=rng.integers(-1, 2), M=rng.integers(-1, 5), n_e=rng.integers(-1, 2),
                  td=rng.integers(-1, 3), tol=rng.choice([0.0, -1.0, np.nan, 1e-4, "x"]),
                  max_iter=rng.choice([0, 1, 2, -3, 2.5]), sigma_rel=rng.choice([1.0, 0.0, np.inf, 1e-9]),
                  u_range=[None, (0, 100), (np.nan, 1.0), (5, 1), "ab"][rng.integers(5)],
                  excited_quantiles=[(0.01, 0.99), (0.9, 0.1), (np.nan, 1)][rng.integers(3)])
        fit_hammerstein(ClosedLoopData(r=rec.r[:n], y=rec.y[:n], u=rec.u[:n], dt=DT), LOOP, HammersteinConfig(**kw))
    else:
        x = rng.standard_normal((3, n)) * 10.0 ** rng.uniform(-6, 3)
        x[rng.integers(3), rng.integers(n)] *= 1e6
        if rng.random() < 0.3:
            x[rng.integers(3), : rng.integers(n)] = 0.0
        fit_hammerstein(ClosedLoopData(r=x[0], y=x[1], u=50.0 + x[2], dt=DT), LOOP, TINY)


def _fuzz_model(rng, rec, fit, base, n: int) -> None:
    """predict / compare / make_baseline on mutated models and hostile settings."""
    m = fit.model
    which = rng.integers(3)
    mutated = m.with_params(a=m.a * rng.uniform(-3, 3, m.a.size), mu=m.mu * rng.choice([1.0, -1.0, 0.0, 1e200]))
    if which == 0:
        predict(mutated, LOOP, ClosedLoopData(r=rec.r[:n], y=rec.y[:n], u=rec.u[:n] + rng.uniform(-5, 5), dt=DT))
    elif which == 1:
        compare(mutated, base, covariance=fit.covariance, tau=[0.02, -1.0, np.nan][rng.integers(3)],
                max_extension=[2.0, -1.0, np.inf, np.nan][rng.integers(4)], confidence=[None, 0.99, 1.0][rng.integers(3)])
    else:
        make_baseline(mutated, R=[200, 3, 10**6, 2.5][rng.integers(4)], tau=[0.02, 0.0][rng.integers(2)],
                      covariance=fit.covariance, f0=LOOP.f0)


def test_public_api_fuzz(rec, tiny_fit):
    """FUZZ_CASES random, often hostile inputs to KnownLoop / ClosedLoopData / HammersteinConfig /
    fit_hammerstein / predict / make_baseline / compare, on tiny records: only IdentificationError may
    come out (the issue's fuzz: IndexError, TypeError, OverflowError, LinAlgError escaped)."""
    rng = np.random.default_rng(2024)
    n = 200 + int(rng.integers(0, 40))
    base = make_baseline(tiny_fit.model, covariance=tiny_fit.covariance, f0=LOOP.f0)
    escaped, refused = [], 0
    for case in range(FUZZ_CASES):
        try:
            kind = case % 3
            if kind == 0:
                _fuzz_vectors(rng, rec, n)
            elif kind == 1:
                _fuzz_fit(rng, rec, n)
            else:
                _fuzz_model(rng, rec, tiny_fit, base, n)
        except IdentificationError:
            refused += 1
        except Exception as exc:  # noqa: BLE001 - collecting what escapes is the point of the test
            escaped.append((case, type(exc).__name__, str(exc)[:120]))
    assert not escaped, escaped[:5]
    assert 0.3 * FUZZ_CASES < refused < FUZZ_CASES  # hostile cases are refused, plausible ones run
