"""gt-valve-health on gt_sim's bags configured only by gt_sim's shipped profile: the simulated
unit is one unit among others -- nothing of gt_sim is imported by the tool, the profile says it all."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from gt_sim import valve
from gt_sim.excitation import CHAPTER3
from gt_sim.simulator import SimConfig
from gt_sim.simulator import simulate as sim_run

from gt_ident.tools.valve_health import main

ROOT = Path(__file__).resolve().parents[3]
PROFILE = ROOT / "gt_sim" / "profiles" / "gt_sim.yaml"
SIG, EXC = "gt_interfaces/msg/TurbineSignals", "gt_interfaces/msg/Excitation"
N = 8192


def _typestore():
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    for name in (SIG, EXC):
        ts.register(get_types_from_msg((ROOT / "gt_interfaces/msg" / (name.rsplit("/", 1)[1] + ".msg")).read_text(),
                                       name))
    return ts


def write_sim_bag(path: Path, rec) -> Path:
    """What gt_sim's node publishes: TurbineSignals (speed_ref_pct = set point + r_e) and Excitation."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    ts = _typestore()
    T, H, S, E = (ts.types[k] for k in ("builtin_interfaces/msg/Time", "std_msgs/msg/Header", SIG, EXC))
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        cs, ce = w.add_connection("/gt/signals", SIG, typestore=ts), w.add_connection("/gt/excitation", EXC, typestore=ts)
        for i in range(len(rec)):
            ns = int(round(float(rec.t[i]) * 1e9)) + 10**18
            h = H(stamp=T(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="gt_sim")
            k = int(rec.k[i])
            m = S(header=h, sample_index=k, sample_period_s=rec.dt, load_fraction=float(rec.load_fraction[i]),
                  n_gp_pct=float(rec.n_gp[i]), speed_ref_pct=float(rec.speed_ref[i] + rec.r_e[i]),
                  t5_k=float(rec.t5[i]), t5_ref_k=float(rec.t5_ref[i]), p2_kpa=float(rec.p2[i]),
                  fuel_demand_pct=float(rec.fuel_demand[i]), vigv_cmd_deg=float(rec.vigv_cmd[i]),
                  load_power_mw=float(rec.load_power[i]), lube_oil_pressure_kpa=float(rec.lube_oil_pressure[i]),
                  t_brg23_k=float(rec.t_brg23[i]), t_gpthrust_k=float(rec.t_gpthrust[i]))
            e = E(header=h, sample_index=k, active=True, r_e_pct=float(rec.r_e[i]), u_e1_pct=float(rec.u_e1[i]),
                  u_e2_deg=float(rec.u_e2[i]), omega_d_mw=float(rec.omega_d[i]))
            w.write(cs, ns, ts.serialize_cdr(m, SIG))
            w.write(ce, ns, ts.serialize_cdr(e, EXC))
    return path


def _record(seed: int, scale: float | None):
    cont = None if scale is None else valve.Contamination(scale=scale)
    return sim_run(SimConfig(sample_rate_hz=10.0, load_fraction=0.7, excitation=CHAPTER3, seed=seed,
                             contamination=cont), N)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    d = tmp_path_factory.mktemp("gtsim")
    return {name: write_sim_bag(d / name, _record(seed, scale))
            for name, seed, scale in (("healthy", 1, None), ("healthy2", 2, None), ("dirty", 3, 1.0))}


def test_gt_sim_bags_with_the_shipped_profile(bags, capsys):
    rc = main(["--profile", str(PROFILE), "--baseline", str(bags["healthy"]), str(bags["healthy2"]),
               str(bags["dirty"]), "--window", str(N), "--hop", str(N), "--json", "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    res = json.loads(cap.out.strip().splitlines()[-1])["results"]
    assert [(Path(r["source"]).name, r["verdict"]) for r in res] == [("healthy2", "HEALTHY"), ("dirty", "FAULT")]
    # where on the stroke: the deposits (3.38) sit at c = 55 and 60 % span; the largest loss is between them
    u = np.linspace(40, 75, 3501)
    u_max = u[np.argmax(valve.delta_f(u, valve.Contamination(scale=1.0)))]
    assert abs(res[1]["location_u_pct"] - u_max) < 3.0, (res[1], u_max)
