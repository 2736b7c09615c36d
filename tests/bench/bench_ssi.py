#!/usr/bin/env python
"""bench_ssi: segmented subspace identification against peers, timed fairly.

(a) One segment, N = 1e4, 1e5, 1e6, n_u = 3, n_y = 2, n = 4, ℓ = 10 block rows (past and future), white
    inputs, 10 % white output noise, on the same data for every method: ours (``gt_ident.subspace.identify``,
    MOESP), SIPPY (``sippy_unipi``, N4SID and MOESP), ``nfoursid`` and SLICOT through octave-control's
    ``n4sid`` (IB01AD + IB01BD, which also computes the Kalman gain); SLICOT's subspace step alone
    (``__sl_ib01ad__``: R factor, SVD, order) is timed beside it.
(b) K = 10 ... 10,000 truly separate segments of 200 samples (each simulated from its own random initial
    state, as separate experiments with gaps between them): time and tracemalloc peak memory of
    ``identify_segments``; ``mem_growth_exponent`` / ``time_growth_exponent`` are log-log slopes in K;
    SLICOT's multi-experiment n4sid at K = 100 and 1000 for reference.

Timing, the same for every method (stated in the JSON under ``timing``): each method runs in its own
process with its libraries already imported and the data loaded (imports and process start are not timed),
makes one untimed warm-up call on the same data, then k timed calls (``time.perf_counter`` / octave
``tic``/``toc`` around the identification call only); the figure is the median.  k = 5 / 3 / 2 at
N = 1e4 / 1e5 / 1e6, and 3 in (b).  A peer that fails (exception, MemoryError, non-finite model) counts
as slower (its speed-up is reported as ``inf`` and listed under ``failures``); one that times out
(``--peer-timeout`` per job) counts with the lower bound timeout / our time, and is not run at larger N.

(c) ``floor_ratio`` per N of (a): our median time over the Hankel-Gram step's FLOP count (N (m L)^2 for the
    symmetric Gram of the m L x N block-Hankel matrix, m = n_u + n_y, L = 2ℓ) at this machine's GEMM rate
    (a warm 1500 x 1500 product, one thread, median of 5); ``floor_ratio_max`` over the N (goal <= 2).
(d) ``lightly_damped``: a case set like real flexible-structure records, made here (``tests/gt_ident/
    ssi_fixtures.flexible_arm``): two modes of damping 0.002/0.01 or 0.005/0.02 (|λ| 0.998-0.9994), an AR(1)
    input, ARMA-coloured output noise at 0.3 or 1 times the output RMS, N = 1024 or 4096, requested order 4 or 6,
    4 seeds each (64 records). Per method (MOESP, N4SID): records refused, records whose Â was reflected into
    the unit circle (``UnstableEstimateWarning``), the median noise-free validation fit on a fresh input, and
    ``n4sid_minus_moesp_fit_mean`` (goal >= -1 point: N4SID as good as MOESP).

Errors: the model (Markov) error |M̂_k - M_k| / max |M_k| over 50 Markov parameters against the true
system, on the noisy data; ``err_ratio_vs_slicot_max`` is ours / SLICOT's (goal <= 1.05).

Peers are benchmark-only and live in their own virtual environment, created by this bench outside the
project venv (``--peer-venv``, default ~/.cache/gt_bench_ssi_venv, with pip from PyPI at pinned versions).
SLICOT needs octave and octave-control, which the bench does not install: when missing it prints how to
install them and counts SLICOT as failed.  The last stdout line is one JSON object.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import tracemalloc
from functools import partial
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]

import numpy as np  # noqa: E402

from timing import median_time, timed  # noqa: E402

PINS = {"sippy_unipi": "1.0.1", "nfoursid": "1.0.2"}
N_STATES, N_U, N_Y, ROWS = 4, 3, 2, 10
NOISE = 0.1
N_MARKOV = 50
K_RUNS = {10_000: 5, 100_000: 3, 1_000_000: 2}
K_SEG_RUNS = 3
SEG_LEN = 200
OCTAVE_HINT = ("install octave and octave-control (Debian/Ubuntu: sudo apt-get install octave octave-control; "
               "bookworm has octave 7.3.0 and octave-control 3.4.0), then rerun")
DEFAULT_VENV = Path.home() / ".cache" / "gt_bench_ssi_venv"


def log(msg: str) -> None:
    print(msg, flush=True)


# --------------------------------------------------------------------------------------------- peer setup
def ensure_peer_venv(venv: Path, timeout: float = 900.0) -> tuple[Path | None, dict[str, str]]:
    """The peers' own virtual environment (created once, outside the project venv); (python, versions)."""
    py = venv / "bin" / "python"
    status: dict[str, str] = {}
    try:
        if not py.exists():
            log(f"creating the benchmark-only peer venv {venv} (not the project venv)")
            base = getattr(sys, "_base_executable", None) or shutil.which("python3") or sys.executable
            subprocess.run([base, "-m", "venv", str(venv)], check=True, capture_output=True, timeout=300)
        spec = [f"{p}=={v}" for p, v in PINS.items()]
        probe = ("import importlib.metadata as m, json; print(json.dumps({p: m.version(p.replace('_', '-')) "
                 f"for p in {list(PINS)!r}}}))")
        r = subprocess.run([str(py), "-c", probe], capture_output=True, text=True, timeout=120)
        have = json.loads(r.stdout) if r.returncode == 0 else {}
        if any(have.get(p) != v for p, v in PINS.items()):
            log(f"installing peers into {venv}: {' '.join(spec)}")
            r = subprocess.run([str(py), "-m", "pip", "install", "-q", *spec], capture_output=True, text=True,
                               timeout=timeout)
            if r.returncode != 0:
                return None, {p: f"unavailable (pip install failed: {r.stderr.strip()[-200:]})" for p in PINS}
        for p, v in PINS.items():
            status[p] = f"{p}=={v} (in {venv})"
        return py, status
    except (OSError, subprocess.SubprocessError, ValueError) as exc:
        return None, {p: f"unavailable ({exc})" for p in PINS}


def octave_status() -> str:
    if shutil.which("octave-cli") is None:
        return f"unavailable: octave-cli not found; {OCTAVE_HINT}"
    try:
        r = subprocess.run(["octave-cli", "--no-gui", "--norc", "--eval",
                            "pkg load control; v = ver('control'); printf('%s %d\\n', v.Version, "
                            "exist('__sl_ib01ad__'))"], capture_output=True, text=True, timeout=120)
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unavailable: {exc}; {OCTAVE_HINT}"
    parts = r.stdout.strip().split()
    if len(parts) < 2 or parts[1] == "0":
        return f"unavailable: octave-control not loadable; {OCTAVE_HINT}"
    return f"octave-control {parts[0]} (SLICOT IB01AD/IB01BD via n4sid)"


# ------------------------------------------------------------------------------------------------------ data
def make_system(seed: int = 0):
    import control
    rng = np.random.default_rng(seed)
    blk = np.zeros((N_STATES, N_STATES))
    blk[:2, :2] = [[0.85, 0.35], [-0.35, 0.85]]
    blk[2:, 2:] = [[0.6, 0.25], [-0.25, 0.6]]
    q, _ = np.linalg.qr(rng.standard_normal((N_STATES, N_STATES)))
    return control.ss(q @ blk @ q.T, rng.standard_normal((N_STATES, N_U)), rng.standard_normal((N_Y, N_STATES)),
                      rng.standard_normal((N_Y, N_U)), 1.0)


def simulate_fast(sys_, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
    """Exact simulation through the eigenbasis (first-order filters; this A is well conditioned)."""
    import scipy.signal as ssig
    a, b, c, d = (np.asarray(m, float) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
    lam, v = np.linalg.eig(a)
    w = np.linalg.inv(v)
    xt0 = np.zeros(a.shape[0], complex) if x0 is None else w @ x0
    drive = u @ (w @ b).T
    xs = np.empty((u.shape[0], a.shape[0]), complex)
    for k in range(a.shape[0]):
        xs[:, k] = ssig.lfilter([0.0, 1.0], [1.0, -lam[k]], drive[:, k], zi=[xt0[k]])[0]
    return (xs @ (c @ v).T).real + u @ d.T


def make_data(sys_, n: int, rng: np.random.Generator, x0_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    u = rng.standard_normal((n, N_U))
    y = simulate_fast(sys_, u, x0_scale * rng.standard_normal(N_STATES)) + NOISE * rng.standard_normal((n, N_Y))
    return u, y


def markov_error(mats: tuple, true) -> float:
    """max_k |M̂_k - M_k| / max_k |M_k| over N_MARKOV Markov parameters (D, CB, CAB, ...)."""
    def mk(a, b, c, d):
        a, b, c, d = (np.asarray(m, float) for m in (a, b, c, d))
        out, x = [d], b
        for _ in range(N_MARKOV - 1):
            out.append(c @ x)
            x = a @ x
        return np.stack(out)
    ref = mk(true.A, true.B, true.C, true.D)
    return float(np.abs(mk(*mats) - ref).max() / np.abs(ref).max())


# --------------------------------------------------------------------------------------------------- ours
def time_ours(fn, k: int) -> tuple[list[float], object]:
    return timed(fn, k, warm_up=True)


# ------------------------------------------------------------------------------------------ peers (children)
def peer_child(name: str, data: str, out: str, k: int) -> None:
    """Runs inside the peer venv: import (untimed), load, warm up, k timed calls, save times and model."""
    d = np.load(data)
    u, y = d["u"], d["y"]
    if name.startswith("sippy"):
        from sippy_unipi import system_identification
        meth = "N4SID" if name == "sippy_n4sid" else "MOESP"

        def call():
            m = system_identification(y.T.copy(), u.T.copy(), meth, SS_fixed_order=N_STATES, SS_f=ROWS,
                                      SS_D_required=True)
            return m.A, m.B, m.C, m.D
    elif name == "nfoursid":
        import pandas as pd
        from nfoursid.nfoursid import NFourSID
        cols_u = [f"u{i}" for i in range(N_U)]
        cols_y = [f"y{i}" for i in range(N_Y)]
        df = pd.DataFrame(np.hstack([u, y]), columns=cols_u + cols_y)

        def call():
            nf = NFourSID(df, output_columns=cols_y, input_columns=cols_u, num_block_rows=ROWS)
            nf.subspace_identification()
            ss_, _ = nf.system_identification(rank=N_STATES)
            return ss_.a, ss_.b, ss_.c, ss_.d
    else:
        raise ValueError(name)
    times, mats = timed(call, k, warm_up=True)
    np.savez(out, times=np.array(times), a=mats[0], b=mats[1], c=mats[2], d=mats[3])


_OCT_LOAD = r"""
pkg load control;
fid = fopen('{data}', 'r'); hdr = fread(fid, 4, 'int64'); K = hdr(1); L = hdr(2); nu = hdr(3); ny = hdr(4);
U = fread(fid, [nu, K * L], 'double')'; Y = fread(fid, [ny, K * L], 'double')'; fclose(fid);
if K == 1
  dat = iddata(Y, U, 1);
else
  dat = iddata(mat2cell(Y, L * ones(1, K), ny), mat2cell(U, L * ones(1, K), nu), 1);
end
sys = n4sid(dat, {n}, 's', {rows});
tf = zeros({k}, 1); ts = zeros({k}, 1);
for r = 1:{k}
  tic; sys = n4sid(dat, {n}, 's', {rows}); tf(r) = toc;
end
if K == 1
  yc = dat.y; uc = dat.u;
  [sv, nr] = __sl_ib01ad__(yc, uc, {rows}, {n}, 1, 0, 1, 1, 0.0, 0.0);
  for r = 1:{k}
    tic; [sv, nr] = __sl_ib01ad__(yc, uc, {rows}, {n}, 1, 0, 1, 1, 0.0, 0.0); ts(r) = toc;
  end
end
[A, B, C, D] = ssdata(sys);
fid = fopen('{out}', 'w'); fwrite(fid, [{k}; tf; ts; size(A, 1); A(:); B(:); C(:); D(:)], 'double'); fclose(fid);
"""


def _read_octave(out: Path) -> tuple[list[float], list[float], tuple]:
    v = np.fromfile(out, dtype=float)
    k = int(v[0])
    tf, ts = v[1:1 + k].tolist(), v[1 + k:1 + 2 * k].tolist()
    p = 1 + 2 * k
    n = int(v[p])
    p += 1
    a = v[p:p + n * n].reshape(n, n, order="F")
    p += n * n
    b = v[p:p + n * N_U].reshape(n, N_U, order="F")
    p += n * N_U
    c = v[p:p + N_Y * n].reshape(N_Y, n, order="F")
    p += N_Y * n
    d = v[p:p + N_Y * N_U].reshape(N_Y, N_U, order="F")
    return tf, ts, (a, b, c, d)


def run_slicot(segs_u: np.ndarray, segs_y: np.ndarray, k: int, tmp: Path, timeout: float) -> dict:
    """SLICOT n4sid on K segments (arrays (K, L, n_u) / (K, L, n_y)); warm-up + k timed calls in octave."""
    kk, length = segs_u.shape[0], segs_u.shape[1]
    data, out, script = tmp / "slicot.bin", tmp / "slicot_out.bin", tmp / "slicot.m"
    out.unlink(missing_ok=True)
    with open(data, "wb") as f:
        np.array([kk, length, N_U, N_Y], dtype=np.int64).tofile(f)
        np.ascontiguousarray(segs_u.reshape(-1, N_U), dtype=float).tofile(f)
        np.ascontiguousarray(segs_y.reshape(-1, N_Y), dtype=float).tofile(f)
    script.write_text(_OCT_LOAD.format(data=data, out=out, n=N_STATES, rows=ROWS, k=k))
    try:
        r = subprocess.run(["octave-cli", "--no-gui", "--norc", str(script)], capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"status": f"timed out after {timeout:.0f} s", "timed_out": True}
    if not out.exists():
        return {"status": f"failed: {(r.stderr.strip() or 'no output')[-200:]}"}
    tf, ts, mats = _read_octave(out)
    return {"status": "ok", "times": tf, "subspace_times": ts if kk == 1 else None, "mats": mats}


def run_python_peer(py: Path, name: str, u: np.ndarray, y: np.ndarray, k: int, tmp: Path, timeout: float) -> dict:
    data, out = tmp / "peer_data.npz", tmp / f"{name}_out.npz"
    out.unlink(missing_ok=True)
    np.savez(data, u=u, y=y)
    try:
        r = subprocess.run([str(py), __file__, "--peer", name, "--data", str(data), "--out", str(out),
                            "--k", str(k)], capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"status": f"timed out after {timeout:.0f} s", "timed_out": True}
    if r.returncode != 0 or not out.exists():
        last = (r.stderr.strip().splitlines() or ["no output"])[-1]
        return {"status": f"failed: {last[-200:]}"}
    res = np.load(out)
    return {"status": "ok", "times": res["times"].tolist(), "mats": (res["a"], res["b"], res["c"], res["d"])}


# ---------------------------------------------------------------------------------------------------- runs
def single_segment(sys_, sizes: list[int], peers: dict[str, object], tmp: Path, timeout: float,
                   rng: np.random.Generator) -> tuple[dict, dict]:
    """Part (a); returns (table, per-peer lists of speed-ups / error ratios / subspace-only speed-ups)."""
    from gt_ident.subspace import identify
    table: dict[str, dict] = {}
    agg: dict[str, dict[str, list]] = {p: {"speed": [], "err": [], "failures": []} for p in peers}
    agg.setdefault("slicot", {"speed": [], "err": [], "failures": []})["subspace_speed"] = []
    dead: dict[str, str] = {}
    for n in sizes:
        u, y = make_data(sys_, n, rng)
        k = K_RUNS.get(n, 3)
        times, res = time_ours(partial(identify, u, y, order=N_STATES, rows=ROWS), k)
        t_ours = float(np.median(times))
        e_ours = markov_error((res.sys.A, res.sys.B, res.sys.C, res.sys.D), sys_)
        row = {"k": k, "ours_s": t_ours, "ours_times_s": times, "ours_markov_err": e_ours, "peers": {}}
        log(f"N={n}: ours median {t_ours:.4f} s of {k} warm runs, Markov error {e_ours:.2e}")
        for p, runner in peers.items():
            if p in dead:
                out = {"status": f"not run: {dead[p]} at a smaller N (counts as slower)", "timed_out": True}
            elif p == "slicot":
                out = run_slicot(u[None], y[None], k, tmp, timeout)
            else:
                out = run_python_peer(runner, p, u, y, k, tmp, timeout)  # type: ignore[arg-type]
            ent = _peer_entry(p, out, t_ours, e_ours, sys_, timeout, agg[p], n)
            if out.get("timed_out"):
                dead.setdefault(p, "timed out")
            row["peers"][p] = ent
            log(f"   {p:12s} {ent['status'][:70]:<12s}" + (
                f" {ent['time_s']:.4f} s  speed-up {ent['speedup']:.2f}  Markov error {ent['markov_err']:.2e} "
                f"(ours/peer {ent['err_ratio']:.3f})" if ent["status"] == "ok" else ""))
        table[str(n)] = row
    return table, agg


def _peer_entry(p: str, out: dict, t_ours: float, e_ours: float, sys_, timeout: float, agg: dict, n: int) -> dict:
    ent: dict = {"status": out["status"]}
    if out["status"] == "ok":
        mats = out["mats"]
        if not all(np.all(np.isfinite(np.asarray(m, float))) for m in mats):
            out = {"status": "failed: non-finite model"}
            ent["status"] = out["status"]
    if out["status"] == "ok":
        t = float(np.median(out["times"]))
        e = markov_error(out["mats"], sys_)
        ent.update(time_s=t, times_s=out["times"], speedup=t / t_ours, markov_err=e, err_ratio=e_ours / e)
        agg["speed"].append(t / t_ours)
        agg["err"].append(e_ours / e)
        if out.get("subspace_times"):
            ts = float(np.median(out["subspace_times"]))
            ent.update(subspace_only_s=ts, subspace_only_speedup=ts / t_ours)
            agg["subspace_speed"].append(ts / t_ours)
    elif out.get("timed_out"):
        ent["speedup_lower_bound"] = timeout / t_ours          # counts as slower, at least this much
        agg["speed"].append(timeout / t_ours)
        agg["failures"].append(f"N={n}: {out['status']}")
    else:
        ent["speedup"] = float("inf")                          # failed: counts as slower
        agg["speed"].append(float("inf"))
        agg["failures"].append(f"N={n}: {out['status'][:120]}")
    return ent


def separate_segments(sys_, counts: list[int], slicot: bool, tmp: Path, timeout: float) -> dict:
    """Part (b): K truly separate segments (own random initial states); ours vs SLICOT multi-experiment."""
    from gt_ident.subspace import identify_segments
    rng = np.random.default_rng(5)
    out: dict = {"times_s": {}, "peak_mib": {}, "markov_err": {}, "slicot": {}}
    for kseg in counts:
        su = rng.standard_normal((kseg, SEG_LEN, N_U))
        sy = np.stack([make_data_segment(sys_, su[i], rng) for i in range(kseg)])
        segs = [(su[i], sy[i]) for i in range(kseg)]
        times, res = time_ours(partial(identify_segments, segs, order=N_STATES, rows=ROWS), K_SEG_RUNS)
        tracemalloc.start()
        identify_segments(segs, order=N_STATES, rows=ROWS)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        t = float(np.median(times))
        e = markov_error((res.sys.A, res.sys.B, res.sys.C, res.sys.D), sys_)
        out["times_s"][str(kseg)] = t
        out["peak_mib"][str(kseg)] = peak / 2 ** 20
        out["markov_err"][str(kseg)] = e
        log(f"segments={kseg}: ours median {t:.3f} s of {K_SEG_RUNS}, peak {peak / 2 ** 20:.1f} MiB, "
            f"Markov error {e:.2e}")
        if slicot and kseg in (100, 1000):
            r = run_slicot(su, sy, K_SEG_RUNS, tmp, timeout)
            ent = {"status": r["status"]}
            if r["status"] == "ok":
                ts = float(np.median(r["times"]))
                es = markov_error(r["mats"], sys_)
                ent.update(time_s=ts, speedup=ts / t, markov_err=es, err_ratio=e / es)
            out["slicot"][str(kseg)] = ent
            log(f"   SLICOT multi-experiment n4sid: {ent}")
        del segs, su, sy
    return out


def make_data_segment(sys_, u: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One separate experiment: its own initial state (5 x standard normal), 10 % output noise."""
    return simulate_fast(sys_, u, 5.0 * rng.standard_normal(N_STATES)) + NOISE * rng.standard_normal((u.shape[0], N_Y))


# ------------------------------------------------------------------------------------------------------ main
def gemm_rate(n: int = 1500, k: int = 5) -> float:
    """FLOP/s of a warm n x n matrix product (2 n^3 FLOPs), median of k."""
    a = np.random.default_rng(0).standard_normal((n, n))
    return 2.0 * n ** 3 / median_time(lambda: a @ a, k)


def floor_ratios(table: dict, rate: float) -> dict[str, float]:
    """Our time per N over the Hankel-Gram FLOP floor N (m L)^2 / rate."""
    mL = (N_U + N_Y) * 2 * ROWS
    return {n: r["ours_s"] / (int(n) * mL ** 2 / rate) for n, r in table.items()}


def lightly_damped() -> dict:
    """Part (d): MOESP and N4SID at the requested order over the flexible-arm-like case set."""
    import warnings

    sys.path.insert(0, str(ROOT / "tests" / "gt_ident"))
    from ssi_fixtures import LIGHTLY_DAMPED, flexible_arm, noise_free_fit

    from gt_ident.subspace import identify
    from gt_ident.subspace.order import UnstableEstimateWarning

    out: dict[str, dict] = {m: {"refused": 0, "reflected": 0, "fits": []} for m in ("moesp", "n4sid")}
    for zeta, noise, n, order in LIGHTLY_DAMPED:
        for seed in range(4):
            u, y, true = flexible_arm(seed, n=n, zeta=zeta, noise=noise)
            for m, o in out.items():
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    try:
                        r = identify(u, y, order=order, rows=10, method=m)
                    except ValueError:
                        o["refused"] += 1
                        o["fits"].append(float("nan"))
                        continue
                o["reflected"] += any(issubclass(w.category, UnstableEstimateWarning) for w in caught)
                o["fits"].append(noise_free_fit(r.sys, true))
    gap = np.array(out["n4sid"]["fits"]) - np.array(out["moesp"]["fits"])
    return {"records": len(gap), "n4sid_minus_moesp_fit_mean": float(np.nanmean(gap)),
            **{m: {"refused": o["refused"], "reflected": o["reflected"],
                   "noise_free_fit_median": float(np.nanmedian(o["fits"]))} for m, o in out.items()}}


def _slope(xs: list[int], ys: list[float]) -> float:
    return float(np.polyfit(np.log(xs), np.log(ys), 1)[0]) if len(xs) > 1 else float("nan")


def _min(v: list[float]) -> float | None:
    return float(min(v)) if v else None


def _max(v: list[float]) -> float | None:
    return float(max(v)) if v else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer")
    ap.add_argument("--data")
    ap.add_argument("--out")
    ap.add_argument("--k", type=int, default=3)
    ap.add_argument("--sizes", default="10000,100000,1000000")
    ap.add_argument("--segments", default="10,100,1000,10000")
    ap.add_argument("--peer-timeout", type=float, default=100.0)
    ap.add_argument("--peer-venv", default=str(DEFAULT_VENV))
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--only", default="", help="comma-separated subset of peers (development)")
    args = ap.parse_args()
    if args.peer:
        peer_child(args.peer, args.data, args.out, args.k)
        return
    if str(ROOT / "gt_ident") not in sys.path:
        sys.path.insert(0, str(ROOT / "gt_ident"))
    sizes = [int(s) for s in args.sizes.split(",") if s]
    counts = [int(s) for s in args.segments.split(",") if s]
    versions: dict[str, str] = {}
    peers: dict[str, object] = {}
    if not args.no_peers:
        py, st = ensure_peer_venv(Path(args.peer_venv))
        versions.update(st)
        if py is not None:
            peers.update({"sippy_n4sid": py, "sippy_moesp": py, "nfoursid": py})
        versions["slicot"] = octave_status()
        peers["slicot"] = None
        if versions["slicot"].startswith("unavailable"):
            log(f"SLICOT: {versions['slicot']} (counted as failed)")
    if args.only:
        peers = {p: v for p, v in peers.items() if p in args.only.split(",")}
    log(f"peers: {json.dumps(versions)}")
    sys_ = make_system(0)
    slicot_ok = "slicot" in peers and not versions.get("slicot", "unavailable").startswith("unavailable")
    run_peers = {p: v for p, v in peers.items() if p != "slicot" or slicot_ok}
    with tempfile.TemporaryDirectory(prefix="bench_ssi_") as td:
        tmp = Path(td)
        table, agg = single_segment(sys_, sizes, run_peers, tmp, args.peer_timeout, np.random.default_rng(1))
        multi = separate_segments(sys_, counts, slicot_ok, tmp, args.peer_timeout)
    rate = gemm_rate()
    floors = floor_ratios(table, rate)
    damped = lightly_damped()
    if "slicot" in peers and not slicot_ok:
        agg["slicot"]["speed"].append(float("inf"))
        agg["slicot"]["failures"].append(versions["slicot"])
    sippy = agg.get("sippy_n4sid", {}).get("speed", []) + agg.get("sippy_moesp", {}).get("speed", [])
    seg_times = [multi["times_s"][str(k)] for k in counts]
    seg_mem = [multi["peak_mib"][str(k)] for k in counts]
    out = {
        "speedup_vs_slicot_min": _min(agg["slicot"]["speed"]),
        "speedup_vs_slicot_subspace_only_min": _min(agg["slicot"].get("subspace_speed", [])),
        "speedup_vs_sippy_min": _min(sippy),
        "speedup_vs_sippy_n4sid_min": _min(agg.get("sippy_n4sid", {}).get("speed", [])),
        "speedup_vs_sippy_moesp_min": _min(agg.get("sippy_moesp", {}).get("speed", [])),
        "speedup_vs_nfoursid_min": _min(agg.get("nfoursid", {}).get("speed", [])),
        "err_ratio_vs_slicot_max": _max(agg["slicot"]["err"]),
        "err_ratio_vs_sippy_max": _max(agg.get("sippy_n4sid", {}).get("err", [])
                                       + agg.get("sippy_moesp", {}).get("err", [])),
        "err_ratio_vs_nfoursid_max": _max(agg.get("nfoursid", {}).get("err", [])),
        "floor_ratio_max": max(floors.values()) if floors else None,
        "floor_ratio": floors,
        "gemm_gflops": rate / 1e9,
        "lightly_damped": damped,
        "segments_10000_s": multi["times_s"].get("10000"),
        "segments_times_s": multi["times_s"],
        "segments_peak_mib": multi["peak_mib"],
        "segments_markov_err": multi["markov_err"],
        "segments_slicot": multi["slicot"],
        "mem_growth_exponent": _slope(counts, seg_mem),
        "time_growth_exponent": _slope(counts, seg_times),
        "single": {n: {"k": r["k"], "ours_s": r["ours_s"], "ours_markov_err": r["ours_markov_err"],
                       "peers": {p: {key: v for key, v in e.items() if key != "times_s"} for p, e in r["peers"].items()}}
                   for n, r in table.items()},
        "failures": {p: a["failures"] for p, a in agg.items() if a["failures"]},
        "timing": (f"every method in its own warm process (imports, data loading and process start untimed), one "
                   f"untimed warm-up call on the same data, then the median of k timed calls: k = "
                   f"{', '.join(f'{K_RUNS.get(n, 3)} at N={n}' for n in sizes)}; k = {K_SEG_RUNS} for the segment "
                   f"counts; perf_counter (Python) / tic-toc (octave) around the identification call; a failure "
                   f"counts as slower (speed-up inf), a timeout ({args.peer_timeout:.0f} s per job) as the lower "
                   f"bound timeout / ours; error = max |Markov error| / max |Markov| over {N_MARKOV} parameters "
                   f"on data with {NOISE:g} output noise, ratio ours / peer"),
        "peer_versions": versions,
        "peer_timeout_s": args.peer_timeout,
        "threads": os.environ.get("OPENBLAS_NUM_THREADS"),
        "load_average_1min_at_end": os.getloadavg()[0],
    }
    print(json.dumps(_finite(out)))


def _finite(v: object) -> object:
    """JSON-safe: a non-finite float (a failed peer's speed-up) becomes the string "inf" / "nan"."""
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if np.isfinite(v) else str(float(v))
    if isinstance(v, np.integer):
        return int(v)
    return v


if __name__ == "__main__":
    main()
