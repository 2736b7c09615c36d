"""Two units side by side on one ROS domain, as a site runs them: the whole gt graph under ``/plant1`` and under
``/plant2`` (each with its unit clock, its recorder and its dashboard), in lockstep. Each bag holds every topic of
its unit and nothing of the other's (its /diagnostics only its own nodes' statuses), a valve fault switched on in
``/plant2`` is flagged there and only there, every node name is unique with both dashboards on, and each page
names its unit."""
from __future__ import annotations

import contextlib
import re
import urllib.request

import numpy as np

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.serialization import deserialize_message

from graph_client import GraphClient
from gt_interfaces.msg import ValveHealth
from gt_ident.bag.reader import index_bag, stream_messages
from gt_ident.data import load_data
from gt_unit.topics import resolve_profile
from launcher import load_graph
from rosharness import GRAPHS, launch_graph, set_params, spin_until

UNITS = ("/plant1", "/plant2")
FAULTY = "/plant2"
RUN = ["sim.lockstep:=true", "sim.real_time_factor:=0.0", "sim.load_fraction:=0.7",
       "sim.excitation_r_e_amp_pct:=4.0", "ident.window_length:=4096", "ident.window_hop:=4096",
       "ident.auto_baseline:=true", "dashboard.port:=0"]
#: what each unit's bag must hold (relative to its namespace), besides /diagnostics
UNIT_TOPICS = ("clock", "signals", "excitation", "truth", "outer_loop", "control/status", "control/controller",
               "ident/valve_health")
K_WINDOWS = 2   # windows entirely after the onset within which the fault is flagged (as tests/integration/test_online)


def _graph(ns: str, tmp_path, seed: int):
    unit = ns.strip("/")
    return load_graph(GRAPHS / "gt.graph.yaml", RUN + [f"sim.seed:={seed}", f"sim.unit_id:={unit}",
                                                       f"ident.baseline_file:={tmp_path / unit}_baseline.json"],
                      namespace=ns, record=str(tmp_path / f"bag_{unit}"), dashboard=True, unit_clock=True)


def _judged(c: GraphClient, since: int = 0) -> list[ValveHealth]:
    return [h for h in c.rx.health if h.window_start >= since
            and h.verdict in (ValveHealth.VERDICT_HEALTHY, ValveHealth.VERDICT_FAULT)]


def _page_title(log: str) -> str:
    url = re.findall(r"dashboard at (http://127\.0\.0\.1:\d+/)", log)[-1]
    with urllib.request.urlopen(url, timeout=20) as r:
        html = r.read().decode()
    return re.search(r"<title>(.*?)</title>", html, re.S).group(1).strip()


def test_two_units_on_one_domain_record_judge_and_show_only_their_own(own_domain, probe, tmp_path):
    node, ex = probe
    with contextlib.ExitStack() as stack:
        runs = {ns: stack.enter_context(launch_graph(_graph(ns, tmp_path, seed), ready_timeout=60.0))
                for ns, seed in zip(UNITS, (11, 12))}
        clients = {ns: stack.enter_context(GraphClient(f"client_{ns.strip('/')}", namespace=ns)) for ns in UNITS}

        # node names: unique across the domain with both dashboards (and their helper nodes) on
        expect = {f"{ns}/{n}" for ns in UNITS for n in ("sim", "ident", "control", "recorder", "dashboard",
                                                         "dashboard_taps")}
        names = lambda: [f"{n_ns.rstrip('/')}/{n}" for n, n_ns in node.get_node_names_and_namespaces()]  # noqa: E731
        assert spin_until(ex, lambda: expect <= set(names()), 30.0), sorted(expect - set(names()))
        seen = names()
        assert len(seen) == len(set(seen)), sorted(n for n in seen if seen.count(n) > 1)

        # both healthy: a baseline each, then HEALTHY windows
        for ns, c in clients.items():
            c.wait(lambda c=c: sum(h.verdict == ValveHealth.VERDICT_HEALTHY for h in c.rx.health) >= 1, 240,
                   f"a healthy window of {ns}")
        onset = {ns: c.sample_index() + 1 for ns, c in clients.items()}
        assert clients[FAULTY].set_fault(True, 1.0).success
        f = clients[FAULTY]
        f.wait(lambda: any(h.verdict == ValveHealth.VERDICT_FAULT for h in _judged(f, onset[FAULTY]))
               or len(_judged(f, onset[FAULTY])) >= K_WINDOWS, 240, f"windows of {FAULTY} after the onset")
        after = _judged(f, onset[FAULTY])
        assert any(h.verdict == ValveHealth.VERDICT_FAULT for h in after[:K_WINDOWS]), \
            [(h.window_start, h.verdict, h.reason) for h in f.rx.health]
        healthy = clients["/plant1"]
        healthy.wait(lambda: len(_judged(healthy, onset["/plant1"])) >= K_WINDOWS, 240,
                     "as many judged windows of /plant1 after the other unit's onset")
        assert not any(h.verdict == ValveHealth.VERDICT_FAULT for h in healthy.rx.health), \
            [(h.window_start, h.verdict, h.max_abs_delta_psi) for h in healthy.rx.health]
        # /diagnostics: each client sees its own unit's verdict (ERROR only where the fault is)
        st = f.diagnostic("valve health")
        assert st is not None and st.name == f"{FAULTY}/ident: valve health" and st.level == DiagnosticStatus.ERROR, st
        st = healthy.diagnostic("valve health")
        assert st is not None and st.name == "/plant1/ident: valve health" and st.level == DiagnosticStatus.OK, st

        # each page names its unit: fetched with both simulators slowed to real time, so the dashboards (at low CPU
        # priority) render them on a CPU the graphs no longer fill
        for ns in UNITS:
            res = set_params(node, ex, f"{ns}/sim", real_time_factor=1.0)[0]
            assert res.successful, res.reason
        titles = {ns: _page_title(run.log) for ns, run in runs.items()}
    for ns in UNITS:
        assert titles[ns] == f"gt dashboard · {ns.strip('/')}", titles

    # the bags, closed: every topic of the unit, none of the other's, only the unit's /diagnostics entries
    sim_profile = resolve_profile("gt_sim")
    for ns in UNITS:
        other = next(u for u in UNITS if u != ns)
        ix = index_bag(tmp_path / f"bag_{ns.strip('/')}")
        topics = set(ix.topics)
        assert {f"{ns}/{t}" for t in UNIT_TOPICS} | {"/diagnostics"} <= topics, sorted(topics)
        assert all(t.startswith(ns + "/") or t == "/diagnostics" for t in topics), sorted(topics)
        assert not any(t.startswith(other) for t in topics)
        statuses = {st.name for m in stream_messages(ix, ["/diagnostics"])
                    for st in deserialize_message(m.data, DiagnosticArray).status}
        assert statuses and all(s.startswith(ns + "/") for s in statuses), sorted(statuses)
        assert {f"{ns}/sim: simulator", f"{ns}/ident: valve health", f"{ns}/control: outer loop",
                f"{ns}/recorder: recorder", f"{ns}/dashboard: page"} <= statuses, sorted(statuses)
        # the offline tools read it with the unit's profile (which names gt's topics as under /gt)
        data = load_data(tmp_path / f"bag_{ns.strip('/')}", sim_profile, ("speed", "fuel_command", "speed_excitation"))
        assert len(data) > 3 * 4096 and np.nanstd(data.values["speed_excitation"]) > 0.5
