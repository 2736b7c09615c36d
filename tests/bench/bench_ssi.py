#!/usr/bin/env python
"""bench_ssi: segmented subspace identification against peers (issue 9).

(a) One segment, N = 1e4, 1e5, 1e6, n_u = 3, n_y = 2, n = 4, ℓ = 10 (rows), on the same data in the same
    run: ours (``gt_ident.subspace.ssi.identify``, MOESP), SIPPY (``sippy_unipi``, N4SID and MOESP), ``nfoursid``,
    and SLICOT through octave-control's ``n4sid``.  Peers run in subprocesses with a wall-clock timeout
    (``--peer-timeout``, default 90 s per run, to keep the whole benchmark near 10 minutes on 2 cores); a
    peer that fails or times out is recorded as such and counts as slower (its speed-up is then a lower
    bound: timeout / our time).  Errors: RMS prediction error on a separate noisy validation record (each
    model's initial state fitted by least squares), ratio ours / peer's.
    ``floor_ratio_max``: our time / the time of one pass that forms the Gram matrix of the 2ℓ(n_u+n_y)-row
    block-Hankel data (chunked, BLAS) and its Cholesky factor.
(b) 10 ... 10,000 segments of 200 samples: time and tracemalloc peak memory of ``identify_segments``;
    ``mem_growth_exponent`` and ``time_growth_exponent`` are log-log slopes against the segment count;
    SLICOT's multi-experiment n4sid at 1,000 segments for reference.

Peers are benchmark-only: missing Python peers are pip-installed into the running interpreter's
environment at pinned versions, octave / octave-control via apt-get; failures are reported, not fatal.
The last stdout line is one JSON object.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[2]
for _pkg in ("gt_sim", "gt_ident", "gt_control"):
    if str(ROOT / _pkg) not in sys.path:
        sys.path.insert(0, str(ROOT / _pkg))

import numpy as np  # noqa: E402

PINS = {"sippy_unipi": "1.0.1", "nfoursid": "1.0.2"}
N_STATES, N_U, N_Y, ROWS = 4, 3, 2, 10
NOISE = 0.1


def log(msg: str) -> None:
    print(msg, flush=True)


# ----------------------------------------------------------------------------------------------- peers setup
def ensure_python_peers() -> dict[str, str]:
    status = {}
    missing = [p for p in PINS if importlib.util.find_spec(p) is None]
    if missing:
        spec = [f"{p}=={PINS[p]}" for p in missing]
        log(f"installing benchmark-only peers: {' '.join(spec)}")
        r = subprocess.run([sys.executable, "-m", "pip", "install", "-q", *spec], capture_output=True, text=True)
        if r.returncode != 0:
            log(f"pip install failed: {r.stderr.strip()[-400:]}")
    for p in PINS:
        if importlib.util.find_spec(p) is None:
            status[p] = "unavailable (pip install failed)"
        else:
            try:
                from importlib.metadata import version
                status[p] = f"{p}=={version(p.replace('_', '-'))}"
            except Exception:  # pragma: no cover
                status[p] = p
    return status


def _octave_ok() -> bool:
    if shutil.which("octave-cli") is None:
        return False
    r = subprocess.run(["octave-cli", "--no-gui", "--eval", "pkg load control; disp(exist('n4sid'))"],
                       capture_output=True, text=True, timeout=120)
    return r.returncode == 0 and r.stdout.strip().endswith("2")


def ensure_octave() -> str:
    try:
        if not _octave_ok():
            log("installing octave + octave-control with apt-get (benchmark-only peer)")
            subprocess.run(["apt-get", "update"], capture_output=True, timeout=600)
            r = subprocess.run(["apt-get", "install", "-y", "octave", "octave-control"], capture_output=True,
                               text=True, timeout=1200, env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"})
            if r.returncode != 0:
                return f"unavailable (apt-get install failed: {r.stderr.strip()[-200:]})"
            if not _octave_ok():
                return "unavailable (octave-control's n4sid not loadable)"
        v = subprocess.run(["octave-cli", "--no-gui", "--eval",
                            "pkg load control; v=ver('control'); printf('%s', v.Version)"],
                           capture_output=True, text=True, timeout=120).stdout.strip()
        return f"octave-control {v} (SLICOT IB01AD/IB01BD via n4sid)"
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"unavailable ({exc})"


# ----------------------------------------------------------------------------------------------------- data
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
    """Exact simulation through the eigenbasis (first-order filters), fast for long records."""
    import scipy.signal as ssig
    a, b, c, d = (np.asarray(m, float) for m in (sys_.A, sys_.B, sys_.C, sys_.D))
    lam, v = np.linalg.eig(a)
    w = np.linalg.inv(v)
    bt = w @ b
    xt0 = np.zeros(a.shape[0], complex) if x0 is None else w @ x0
    xs = np.empty((u.shape[0], a.shape[0]), complex)
    drive = u @ bt.T                                   # (N, n) complex
    for k in range(a.shape[0]):
        # x_{t+1} = λ x_t + drive_t, x_0 given
        out, _ = ssig.lfilter([0.0, 1.0], [1.0, -lam[k]], drive[:, k], zi=[xt0[k]])
        xs[:, k] = out
    return (xs @ (c @ v).T).real + u @ d.T


def make_data(sys_, n: int, rng: np.random.Generator, clean: bool = False):
    u = rng.standard_normal((n, N_U))
    y0 = simulate_fast(sys_, u, rng.standard_normal(N_STATES))
    y = y0 + NOISE * rng.standard_normal((n, N_Y))
    return (u, y, y0) if clean else (u, y)


def val_error(sys_mats, uv: np.ndarray, yv: np.ndarray) -> float:
    import control
    from gt_ident.subspace.invariants import prediction_error
    a, b, c, d = sys_mats
    rms = prediction_error(control.ss(a, b, c, d, 1.0), uv, yv)[0]
    return float(np.sqrt(np.mean(rms ** 2)))


# ------------------------------------------------------------------------------------------------- ours/floor
def run_ours(u: np.ndarray, y: np.ndarray, repeats: int) -> tuple[float, tuple]:
    from gt_ident.subspace.ssi import identify
    best, res = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = identify(u, y, order=N_STATES, rows=ROWS)
        best = min(best, time.perf_counter() - t0)
    s = res.sys
    return best, (s.A, s.B, s.C, s.D)


def run_floor(u: np.ndarray, y: np.ndarray, repeats: int) -> float:
    """One chunked pass: Gram of the 2ℓ(n_u+n_y)-row block-Hankel matrix, then its Cholesky factor."""
    z = np.hstack([u, y])
    rows, m = 2 * ROWS, z.shape[1]
    j = z.shape[0] - rows + 1
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        g = np.zeros((rows * m, rows * m))
        for c0 in range(0, j, 4096):
            c1 = min(j, c0 + 4096)
            win = np.lib.stride_tricks.sliding_window_view(z[c0:c1 + rows - 1], rows, axis=0)
            h = win.reshape(c1 - c0, m * rows)          # column layout irrelevant for the cost
            g += h.T @ h
        np.linalg.cholesky(g + 1e-12 * np.trace(g) * np.eye(g.shape[0]))
        best = min(best, time.perf_counter() - t0)
    return best


# ------------------------------------------------------------------------------------------ peers (children)
def peer_child(name: str, data: str, out: str) -> None:
    """Runs inside a subprocess: identify with one Python peer, write time and matrices."""
    d = np.load(data)
    u, y = d["u"], d["y"]
    if name.startswith("sippy"):
        from sippy_unipi import system_identification
        meth = "N4SID" if name == "sippy_n4sid" else "MOESP"
        t0 = time.perf_counter()
        mdl = system_identification(y.T.copy(), u.T.copy(), meth, SS_fixed_order=N_STATES, SS_f=ROWS,
                                    SS_D_required=True)
        el = time.perf_counter() - t0
        mats = (mdl.A, mdl.B, mdl.C, mdl.D)
    elif name == "nfoursid":
        import pandas as pd
        from nfoursid.nfoursid import NFourSID
        cols_u = [f"u{i}" for i in range(N_U)]
        cols_y = [f"y{i}" for i in range(N_Y)]
        df = pd.DataFrame(np.hstack([u, y]), columns=cols_u + cols_y)
        t0 = time.perf_counter()
        nf = NFourSID(df, output_columns=cols_y, input_columns=cols_u, num_block_rows=ROWS)
        nf.subspace_identification()
        ss_, _ = nf.system_identification(rank=N_STATES)
        el = time.perf_counter() - t0
        mats = (ss_.a, ss_.b, ss_.c, ss_.d)
    else:
        raise ValueError(name)
    np.savez(out, time=el, a=mats[0], b=mats[1], c=mats[2], d=mats[3])


_OCT_SINGLE = r"""
pkg load control;
fid = fopen('{data}', 'r'); hdr = fread(fid, 3, 'int64'); N = hdr(1); nu = hdr(2); ny = hdr(3);
U = fread(fid, [nu, N], 'double')'; Y = fread(fid, [ny, N], 'double')'; fclose(fid);
dat = iddata(Y, U, 1);
tic; sys = n4sid(dat, {n}, 's', {rows}); t = toc;
[A, B, C, D] = ssdata(sys);
fid = fopen('{out}', 'w'); fwrite(fid, [t; size(A, 1); A(:); B(:); C(:); D(:)], 'double'); fclose(fid);
"""

_OCT_MULTI = r"""
pkg load control;
fid = fopen('{data}', 'r'); hdr = fread(fid, 4, 'int64'); K = hdr(1); L = hdr(2); nu = hdr(3); ny = hdr(4);
U = fread(fid, [nu, K * L], 'double')'; Y = fread(fid, [ny, K * L], 'double')'; fclose(fid);
Uc = mat2cell(U, L * ones(1, K), nu); Yc = mat2cell(Y, L * ones(1, K), ny);
dat = iddata(Yc, Uc, 1);
tic; sys = n4sid(dat, {n}, 's', {rows}); t = toc;
[A, B, C, D] = ssdata(sys);
fid = fopen('{out}', 'w'); fwrite(fid, [t; size(A, 1); A(:); B(:); C(:); D(:)], 'double'); fclose(fid);
"""


def _read_octave(out: Path) -> tuple[float, tuple]:
    v = np.fromfile(out, dtype=float)
    t, n = float(v[0]), int(v[1])
    p = 2
    a = v[p:p + n * n].reshape(n, n, order="F"); p += n * n
    b = v[p:p + n * N_U].reshape(n, N_U, order="F"); p += n * N_U
    c = v[p:p + N_Y * n].reshape(N_Y, n, order="F"); p += N_Y * n
    d = v[p:p + N_Y * N_U].reshape(N_Y, N_U, order="F")
    return t, (a, b, c, d)


def run_peer(name: str, u: np.ndarray, y: np.ndarray, tmp: Path, timeout: float) -> dict:
    """Run a peer in a subprocess; returns {status, time, mats}."""
    out = tmp / f"{name}_out.bin"
    out.unlink(missing_ok=True)
    try:
        if name == "slicot":
            data = tmp / "data.bin"
            with open(data, "wb") as f:
                np.array([u.shape[0], N_U, N_Y], dtype=np.int64).tofile(f)
                np.ascontiguousarray(u, dtype=float).tofile(f)   # sample-major = column-major (nu, N) for fread
                np.ascontiguousarray(y, dtype=float).tofile(f)
            script = tmp / "single.m"
            script.write_text(_OCT_SINGLE.format(data=data, n=N_STATES, rows=ROWS, out=out))
            r = subprocess.run(["octave-cli", "--no-gui", "--norc", str(script)], capture_output=True,
                               text=True, timeout=timeout)
            if r.returncode != 0 or not out.exists():
                return {"status": f"failed: {r.stderr.strip()[-300:]}", "time": None}
            t, mats = _read_octave(out)
        else:
            data = tmp / "data.npz"
            np.savez(data, u=u, y=y)
            outp = tmp / f"{name}_out.npz"
            outp.unlink(missing_ok=True)
            r = subprocess.run([sys.executable, __file__, "--peer", name, "--data", str(data), "--out", str(outp)],
                               capture_output=True, text=True, timeout=timeout)
            if r.returncode != 0 or not outp.exists():
                last = (r.stderr.strip().splitlines() or ["no output"])[-1]
                return {"status": f"failed: {last[-200:]}", "time": None}
            res = np.load(outp)
            t, mats = float(res["time"]), (res["a"], res["b"], res["c"], res["d"])
        if not all(np.all(np.isfinite(m)) for m in mats):
            return {"status": "failed: non-finite model", "time": t}
        return {"status": "ok", "time": t, "mats": mats}
    except subprocess.TimeoutExpired:
        return {"status": f"timed out after {timeout:.0f} s (counts as slower)", "time": None}


def run_slicot_multi(segs_u: np.ndarray, segs_y: np.ndarray, tmp: Path, timeout: float) -> dict:
    k, length = segs_u.shape[0], segs_u.shape[1]
    data, out, script = tmp / "multi.bin", tmp / "multi_out.bin", tmp / "multi.m"
    out.unlink(missing_ok=True)
    with open(data, "wb") as f:
        np.array([k, length, N_U, N_Y], dtype=np.int64).tofile(f)
        np.ascontiguousarray(segs_u.reshape(-1, N_U), dtype=float).tofile(f)
        np.ascontiguousarray(segs_y.reshape(-1, N_Y), dtype=float).tofile(f)
    script.write_text(_OCT_MULTI.format(data=data, n=N_STATES, rows=ROWS, out=out))
    try:
        r = subprocess.run(["octave-cli", "--no-gui", "--norc", str(script)], capture_output=True, text=True,
                           timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"status": f"timed out after {timeout:.0f} s", "time": None}
    if r.returncode != 0 or not out.exists():
        return {"status": f"failed: {r.stderr.strip()[-300:]}", "time": None}
    return {"status": "ok", "time": _read_octave(out)[0]}


# ------------------------------------------------------------------------------------------------------ main
def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--peer")
    ap.add_argument("--data")
    ap.add_argument("--out")
    ap.add_argument("--sizes", default="10000,100000,1000000")
    ap.add_argument("--segments", default="10,100,1000,10000")
    ap.add_argument("--peer-timeout", type=float, default=90.0)
    ap.add_argument("--no-peers", action="store_true")
    ap.add_argument("--only", default="", help="comma-separated subset of peers (development)")
    args = ap.parse_args()
    if args.peer:
        peer_child(args.peer, args.data, args.out)
        return

    from gt_ident.subspace.segments import identify_segments
    sizes = [int(s) for s in args.sizes.split(",") if s]
    seg_counts = [int(s) for s in args.segments.split(",") if s]
    versions: dict[str, str] = {}
    peers: list[str] = []
    if not args.no_peers:
        versions.update(ensure_python_peers())
        versions["slicot"] = ensure_octave()
        if "unavailable" not in versions.get("sippy_unipi", "unavailable"):
            peers += ["sippy_n4sid", "sippy_moesp"]
        if "unavailable" not in versions.get("nfoursid", "unavailable"):
            peers.append("nfoursid")
        if not versions["slicot"].startswith("unavailable"):
            peers.append("slicot")
    if args.only:
        peers = [p for p in peers if p in args.only.split(",")]
    log(f"peers: {json.dumps(versions)}")
    log(f"threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}; peer timeout "
        f"{args.peer_timeout:.0f} s per run")
    sys_ = make_system(0)
    rng = np.random.default_rng(1)
    uv, yv, yv0 = make_data(sys_, 5000, rng, clean=True)
    run_ours(uv, yv, 2)          # warm-up (lazy imports, first-call costs) before anything is timed
    run_floor(uv, yv, 2)
    table: dict[str, dict] = {}
    speed: dict[str, list[float]] = {p: [] for p in peers}
    errs: dict[str, list[float]] = {p: [] for p in peers}
    model_errs: dict[str, list[float]] = {p: [] for p in peers}
    err_best: list[float] = []
    model_best: list[float] = []
    floors: list[float] = []
    dead: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="bench_ssi_") as td:
        tmp = Path(td)
        for n in sizes:
            u, y = make_data(sys_, n, rng)
            reps = 10 if n <= 10_000 else (3 if n <= 100_000 else 1)
            t_ours, mats = run_ours(u, y, reps)
            e_ours = val_error(mats, uv, yv)
            m_ours = val_error(mats, uv, yv0)          # model error: against the noise-free validation output
            t_floor = run_floor(u, y, reps)
            floors.append(t_ours / t_floor)
            row = {"ours_s": t_ours, "ours_val_rms": e_ours, "ours_model_rms": m_ours, "floor_s": t_floor,
                   "peers": {}}
            log(f"N={n}: ours {t_ours:.4f} s (val RMS {e_ours:.4f}), floor {t_floor:.4f} s, "
                f"ratio {t_ours / t_floor:.2f}")
            peer_errs, peer_merrs = [], []
            for p in peers:
                if p in dead:
                    res = {"status": f"not run: {dead[p]} at a smaller N (counts as slower)", "time": None}
                else:
                    res = run_peer(p, u, y, tmp, args.peer_timeout)
                ent = {"status": res["status"], "time_s": res["time"]}
                if res["status"] == "ok":
                    e = val_error(res["mats"], uv, yv)
                    me = val_error(res["mats"], uv, yv0)
                    ent.update(val_rms=e, speedup=res["time"] / t_ours, err_ratio=e_ours / e,
                               model_err_ratio=m_ours / me)
                    model_errs[p].append(m_ours / me)
                    peer_merrs.append(me)
                    speed[p].append(res["time"] / t_ours)
                    errs[p].append(e_ours / e)
                    peer_errs.append(e)
                else:
                    if res["status"].startswith("timed out") or res["status"].startswith("not run"):
                        speed[p].append(args.peer_timeout / t_ours)   # lower bound
                        dead.setdefault(p, "timed out")
                    ent["speedup_lower_bound"] = args.peer_timeout / t_ours if "timed" in res["status"] else None
                row["peers"][p] = ent
                log(f"   {p:12s} {res['status']:<10.60s} "
                    + (f"{res['time']:.4f} s  speed-up {res['time'] / t_ours:6.1f}  err ratio {ent['err_ratio']:.4f}"
                       + f"  model-err ratio {ent['model_err_ratio']:.3f}" if res["status"] == "ok" else ""))
            if peer_errs:
                err_best.append(e_ours / min(peer_errs))
                model_best.append(m_ours / min(peer_merrs))
            table[str(n)] = row
            del u, y

        # (b) many short segments
        seg_times, seg_mem, seg_cpu = [], [], []
        multi_ref = None
        srng = np.random.default_rng(5)
        for k in seg_counts:
            su = srng.standard_normal((k, 200, N_U))
            sy = np.empty((k, 200, N_Y))
            big = simulate_fast(sys_, su.reshape(-1, N_U))            # inputs continue; states differ per seg
            sy[:] = big.reshape(k, 200, N_Y) + NOISE * srng.standard_normal((k, 200, N_Y))
            segs = [(su[i], sy[i]) for i in range(k)]
            best, best_cpu = np.inf, np.inf
            for _ in range(3):
                t0, c0 = time.perf_counter(), time.process_time()
                res = identify_segments(segs, order=N_STATES, rows=ROWS)
                best = min(best, time.perf_counter() - t0)
                best_cpu = min(best_cpu, time.process_time() - c0)
            seg_cpu.append(best_cpu)
            tracemalloc.start()
            identify_segments(segs, order=N_STATES, rows=ROWS)
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
            seg_times.append(best)
            seg_mem.append(peak)
            log(f"segments={k}: {best:.3f} s (CPU {best_cpu:.3f} s), peak {peak / 2 ** 20:.1f} MiB, val RMS "
                f"{val_error((res.sys.A, res.sys.B, res.sys.C, res.sys.D), uv, yv):.4f}")
            if k == 1000 and "slicot" in peers:
                multi_ref = run_slicot_multi(su, sy, tmp, args.peer_timeout)
                log(f"   SLICOT multi-experiment n4sid, 1000 segments: {multi_ref}")
            del segs, su, sy, big

    def slope(xs: list[int], ys: list[float]) -> float:
        return float(np.polyfit(np.log(xs), np.log(ys), 1)[0]) if len(xs) > 1 else float("nan")

    def mn(v: list[float]) -> float | None:
        return float(min(v)) if v else None

    def mx(v: list[float]) -> float | None:
        return float(max(v)) if v else None

    sippy_speed = speed.get("sippy_n4sid", []) + speed.get("sippy_moesp", [])
    out = {
        "speedup_vs_sippy_min": mn(sippy_speed),
        "speedup_vs_sippy_n4sid_min": mn(speed.get("sippy_n4sid", [])),
        "speedup_vs_sippy_moesp_min": mn(speed.get("sippy_moesp", [])),
        "speedup_vs_nfoursid_min": mn(speed.get("nfoursid", [])),
        "speedup_vs_slicot_min": mn(speed.get("slicot", [])),
        "err_ratio_vs_slicot_max": mx(errs.get("slicot", [])),
        "err_ratio_vs_sippy_max": mx(errs.get("sippy_n4sid", []) + errs.get("sippy_moesp", [])),
        "err_ratio_vs_nfoursid_max": mx(errs.get("nfoursid", [])),
        "err_ratio_vs_best_peer_max": mx(err_best),
        "model_err_ratio_vs_slicot_max": mx(model_errs.get("slicot", [])),
        "model_err_ratio_vs_sippy_max": mx(model_errs.get("sippy_n4sid", []) + model_errs.get("sippy_moesp", [])),
        "model_err_ratio_vs_nfoursid_max": mx(model_errs.get("nfoursid", [])),
        "model_err_ratio_vs_best_peer_max": mx(model_best),
        "floor_ratio_max": mx(floors),
        "floor_ratio_by_n": {str(n): f for n, f in zip(sizes, floors)},
        "segments_10000_s": seg_times[seg_counts.index(10000)] if 10000 in seg_counts else None,
        "segments_10000_cpu_s": seg_cpu[seg_counts.index(10000)] if 10000 in seg_counts else None,
        "segments_times_s": dict(zip(map(str, seg_counts), seg_times)),
        "segments_peak_mib": {str(k): m / 2 ** 20 for k, m in zip(seg_counts, seg_mem)},
        "mem_growth_exponent": slope(seg_counts, seg_mem),
        "time_growth_exponent": slope(seg_counts, seg_times),
        "slicot_multi_1000_s": None if multi_ref is None else multi_ref["time"],
        "ours_s": {k: v["ours_s"] for k, v in table.items()},
        "peer_s": {k: {p: e["time_s"] for p, e in v["peers"].items()} for k, v in table.items()},
        "peer_status": {k: {p: e["status"][:60] for p, e in v["peers"].items()} for k, v in table.items()},
        "peer_versions": versions,
        "peer_timeout_s": args.peer_timeout,
        "load_average_1min_at_end": os.getloadavg()[0],
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
