"""A client of a running gt graph: one rclpy node that listens to every topic of one unit (``/gt`` unless
given another namespace), calls the services
and waits (always with a timeout) for conditions on what it received. Used by the demo and by the
headless integration tests.
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rcl_interfaces.srv import SetParametersAtomically
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool, Trigger

from gt_ros import service_call
from gt_ros.diagnostics import in_namespace
from gt_interfaces.msg import (
    ControllerStatus,
    GeneralizedPlant,
    HammersteinModel,
    TurbineSignals,
    ValveHealth,
)
from gt_interfaces.srv import SetExcitation, SetFault, SetLoad, SetScenario

#: Chapter-3 excitation amplitude on the speed reference [%] while the outer loop is ACTIVE. The outer loop
#: regulates the speed, so it answers the excitation too; at 4 % (the bypass experiments' amplitude) its VIGV
#: row sat at its limits in more than 10 % of the window's samples in 2 of 5 live one-stream runs, and its
#: fuel saturated in another, so the valve was not judged. At 2 % neither row reaches a limit on gt_sim
#: (offline, design of tests/gt_ident/outer_sim.py) and a healthy valve's max |dPsi| is 0.0001-0.0005
#: (FAULT at 0.039 with the contamination).
R_E_ACTIVE_PCT = 2.0

STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class WaitTimeout(TimeoutError):
    """A condition on the graph did not become true in time."""


@dataclass
class Received:
    """Everything the client heard, in arrival order (signals keyed by sample index). Of the per-sample
    streams only /gt/signals is taken: a Python client that also took excitation, truth and commands
    would lag an accelerated graph, and would count as a reader the simulator waits for."""

    signals: dict[int, TurbineSignals] = field(default_factory=dict)
    status: list[ControllerStatus] = field(default_factory=list)
    models: list[HammersteinModel] = field(default_factory=list)
    health: list[ValveHealth] = field(default_factory=list)
    plants: list[GeneralizedPlant] = field(default_factory=list)
    diagnostics: list[DiagnosticArray] = field(default_factory=list)


class GraphClient:
    """Spin a probe node in a background thread; thread-safe reads of `Received` through `lock`."""

    def __init__(self, name: str = "gt_client", namespace: str = "/gt"):
        self.ns = namespace.rstrip("/")        # the unit's namespace: its topics, services and /diagnostics entries
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = Node(name, context=self.ctx)
        self.rx = Received()
        self.lock = threading.RLock()
        self.last_signal: TurbineSignals | None = None
        n = self.node
        n.create_subscription(TurbineSignals, f"{self.ns}/signals", self._on_signal, STREAM)
        n.create_subscription(ControllerStatus, f"{self.ns}/control/status", self._listed(self.rx.status), 100)
        n.create_subscription(HammersteinModel, f"{self.ns}/ident/hammerstein", self._listed(self.rx.models), LATCHED)
        n.create_subscription(ValveHealth, f"{self.ns}/ident/valve_health", self._listed(self.rx.health), LATCHED)
        n.create_subscription(GeneralizedPlant, f"{self.ns}/ident/plant", self._listed(self.rx.plants), LATCHED)
        n.create_subscription(DiagnosticArray, "/diagnostics", self._listed(self.rx.diagnostics), 100)
        self._ex = EventsExecutor(context=self.ctx)
        self._ex.add_node(n)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    # -- receiving --------------------------------------------------------------------------------
    def _spin(self) -> None:
        while not self._stop.is_set():
            try:
                self._ex.spin_once(timeout_sec=0.05)
            except Exception:  # shutdown races end the loop
                if self._stop.is_set():
                    return
                raise

    def _on_signal(self, m: TurbineSignals) -> None:
        with self.lock:
            self.last_signal = m
            self.rx.signals[m.sample_index] = m

    def _listed(self, store: list):
        def cb(m) -> None:
            with self.lock:
                store.append(m)
        return cb

    def wait(self, pred: Callable[[], bool], timeout: float, what: str = "condition") -> None:
        """Wait until pred() (evaluated under the lock) is true; raise WaitTimeout after timeout s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if pred():
                    return
            time.sleep(0.02)
        raise WaitTimeout(f"timed out after {timeout:.0f} s waiting for {what}")

    def sample_index(self) -> int:
        with self.lock:
            return -1 if self.last_signal is None else int(self.last_signal.sample_index)

    def wait_samples(self, n: int, timeout: float) -> int:
        """Wait until n more samples were published; returns the newest sample index."""
        k0 = self.sample_index()
        self.wait(lambda: self.last_signal is not None and self.last_signal.sample_index >= k0 + n, timeout,
                  f"{n} samples")
        return self.sample_index()

    def step_response(self, k0: int, base: float, step: float, n: int, timeout: float = 120.0) -> list:
        """Signals from a load step on: the first sample at or after k0 whose load fraction moved by more
        than half the step from base, 4 samples before it, and n after. The client may lag the simulator,
        so the step is found in the data, not assumed at the sample where it was requested."""
        found: list[int] = []

        def seen() -> bool:
            for k in range(found[0] if found else k0, self.sample_index() + 1):
                m = self.rx.signals.get(k)
                if m is not None and abs(m.load_fraction - base) > abs(step) / 2:
                    found[:] = [k]
                    return True
            return False

        self.wait(seen, timeout, "the load step in the measurements")
        k = found[0]
        self.wait(lambda: self.sample_index() >= k + n, timeout, "the step response")
        with self.lock:
            sig = [self.rx.signals[i] for i in range(k - 4, k + n) if i in self.rx.signals]
        if len(sig) < n:
            raise WaitTimeout(f"step response incomplete: {len(sig)} of {n + 4} samples received")
        return sig

    def first_fault_after(self, onset: int, k_windows: int, timeout: float) -> tuple[list, int]:
        """The valve-health verdicts of the windows that start at or after sample ``onset``, once one is FAULT,
        and the index of the first FAULT among them. Waits ``timeout`` s for a FAULT or ``k_windows`` such
        windows, then up to 60 s more for the FAULT (WaitTimeout without one)."""
        after = lambda: [h for h in self.rx.health if h.window_start >= onset]  # noqa: E731
        self.wait(lambda: any(h.verdict == ValveHealth.VERDICT_FAULT for h in after()) or len(after()) >= k_windows,
                  timeout, "windows after the onset")
        self.wait(lambda: any(h.verdict == ValveHealth.VERDICT_FAULT for h in after()), 60, "a FAULT verdict")
        with self.lock:
            got = after()
        return got, next(i for i, h in enumerate(got) if h.verdict == ValveHealth.VERDICT_FAULT)

    # -- services ---------------------------------------------------------------------------------
    def call(self, srv_type, name: str, timeout: float = 20.0, resend_s: float | None = service_call.RESEND_S,
             **fields):
        """The response of service ``name`` to a request with ``fields``, sent again while unanswered
        (`gt_ros.service_call`; ``resend_s`` None: once); WaitTimeout when there is none within ``timeout``."""
        cli = self.node.create_client(srv_type, name)
        try:
            if not cli.wait_for_service(timeout_sec=timeout):
                raise WaitTimeout(f"service {name} not available")
            req = srv_type.Request()
            for k, v in fields.items():
                setattr(req, k, v)
            res = service_call.call(cli, req, timeout, resend_s)   # this client's thread spins its node
            if res is None:
                raise WaitTimeout(f"service {name} did not answer")
            return res
        finally:
            self.node.destroy_client(cli)

    def set_load(self, fraction: float, ramp_per_s: float = 0.0):
        return self.call(SetLoad, f"{self.ns}/sim/set_load", load_fraction=float(fraction), ramp_per_s=float(ramp_per_s))

    def set_fault(self, enabled: bool, scale: float = 1.0):
        return self.call(SetFault, f"{self.ns}/sim/set_fault", enabled=enabled, scale=float(scale))

    def set_excitation(self, enabled: bool, r_e: float = 0.0, fuel: float = 0.0, vigv: float = 0.0,
                       load: float = 0.0, seed: int = 0):
        return self.call(SetExcitation, f"{self.ns}/sim/set_excitation", enabled=enabled, r_e_amp_pct=float(r_e),
                         fuel_amp_fraction=float(fuel), vigv_amp_fraction=float(vigv),
                         load_amp_fraction=float(load), seed=int(seed))

    def identify_plant(self, load: float, settle_samples: int, timeout: float, tol: float = 0.03):
        """One 5.4 experiment: the load set, ``settle_samples`` samples to settle, the fuel/VIGV/load
        excitation (5 % each) on until ident publishes a GeneralizedPlant within ``tol`` of the load, then
        off. Returns that plant; WaitTimeout after ``timeout`` s without one."""
        assert self.set_load(load).success
        self.wait_samples(settle_samples, 120)
        assert self.set_excitation(True, fuel=0.05, vigv=0.05, load=0.05).success
        near = lambda: [p for p in self.rx.plants if abs(p.load_fraction - load) < tol]  # noqa: E731
        self.wait(lambda: bool(near()), timeout, f"the plant at load {load}")
        assert self.set_excitation(False).success
        with self.lock:
            return near()[-1]

    def set_scenario(self, yaml_text: str):
        # a scenario restarts the simulation: sent once, never twice
        return self.call(SetScenario, f"{self.ns}/sim/set_scenario", resend_s=None, scenario_yaml=yaml_text)

    def enable_control(self, flag: bool):
        return self.call(SetBool, f"{self.ns}/control/enable", data=bool(flag))

    def set_baseline(self):
        return self.call(Trigger, f"{self.ns}/ident/set_baseline")

    def set_parameters(self, node: str, **values):
        """Set parameters of one of the unit's nodes in ONE change (``~/set_parameters_atomically``): its
        callbacks see them together, so keys that depend on each other (a fault and its growth) go at once.
        Returns the SetParametersResult (successful, reason)."""
        params = [Parameter(k, value=v).to_parameter_msg() for k, v in values.items()]
        return self.call(SetParametersAtomically, f"{self.ns}/{node}/set_parameters_atomically",
                         parameters=params).result

    # -- diagnostics --------------------------------------------------------------------------------
    def diagnostic(self, name_part: str):
        """The newest DiagnosticStatus of the unit's nodes whose name contains name_part (or None)."""
        with self.lock:
            for arr in reversed(self.rx.diagnostics):
                for st in arr.status:
                    if name_part in st.name and in_namespace(st.name, self.ns):
                        return st
        return None

    def diagnostic_values(self, name_part: str) -> dict[str, str] | None:
        """The key-values of `diagnostic` (None when there is no such status yet)."""
        st = self.diagnostic(name_part)
        return None if st is None else {kv.key: kv.value for kv in st.values}

    def diagnostic_history(self, name_part: str) -> list[dict[str, str]]:
        """The key-values of every DiagnosticStatus received so far of the unit's nodes whose name contains
        name_part, oldest first."""
        with self.lock:
            return [{kv.key: kv.value for kv in st.values} for arr in self.rx.diagnostics for st in arr.status
                    if name_part in st.name and in_namespace(st.name, self.ns)]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._ex.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)

    def __enter__(self) -> "GraphClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
