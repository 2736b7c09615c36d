"""The fuel-valve monitor of one unit: from a window's refit result to the verdict it publishes (no ROS).

Every entry point that judges a valve over time -- the live ident node, ``gt-valve-health`` and
``gt-fleet valve-health`` -- feeds its windows, in time order, through one `ValveMonitor`:

1. `ValveMonitor.reference` is what the next window is fitted against (`pipeline.refit`): the healthy
   baseline and the references carried over from it (`pipeline.BaselineSet`), and the series' generation;
2. `ValveMonitor.judge` takes the window's result (its ``outer_loop`` is the outer-loop condition it was
   taken under: the fingerprint of the fuel path inside its known loop, "" without an ACTIVE outer loop) and
   its times, and returns the `Judgement`: the verdict to publish and what to log.

What `judge` decides:

* a window with a trusted model whose condition has no reference yet (`refit` said: another condition's
  baseline) gets one carried over from the last window judged (`valve_health.bridge_baseline`: chained
  differences, the accumulated ΔΨ is kept, the band widens by what is carried), if that window ended at most
  ``bridge_max_gap_s`` before this one started; otherwise it stays INVALID and the refusal is warned once
  per condition (`pipeline.carry_refusal`);
* every judged window (HEALTHY or FAULT) is remembered as the one to carry from and goes into the trend
  series, unless a new baseline came while it was fitted (its generation is then another's);
* with ``auto_baseline``, the first window with a trusted model becomes the healthy baseline.

A new baseline (`install`) starts a new series: carried references, the trend and the conditions warned
about are cleared, and the window the baseline was made from, compared with it, is the last judged window
(so a redesign right after it carries the reference on). Given a baseline file, the monitor keeps it, the carried references,
the last judged window and the trend next to it (`online.baseline`: ``<baseline_file>.bridges/``) and
`load` reads them back after a restart. The gap between two windows is measured on the signal time: the
window's ``span_s`` (start, end) [s], by default its sample indices times the sample period (the live node);
the offline tools give their data's times. `assess` is the offline tools' path: a window read from a bag with
the outer loop (`gt_ident.data`) brings the controllers published up to its end, taken as the node keeps them
(`streams.record_controllers`); one refused is named in the reason of a window that is INVALID. `carry` /
`resume` hand what carries a reference on (the carried references and the last judged window with its span)
from one record to the next (gt-fleet's files of a unit). Thread-safe: the node's fit thread judges while its executor
installs a baseline and reads the diagnostics.
"""
from __future__ import annotations

import collections
import dataclasses
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from gt_ident.hammerstein import HammersteinConfig, IdentificationError, KnownLoop, ValveBaseline
from gt_ident.online.baseline import (bridges_dir, load_bridges, load_judged, load_trend, save_bridge, save_judged,
                                      save_trend)
from gt_ident.hammerstein import OuterFuelPath
from gt_ident.online.pipeline import (BaselineSet, Verdict, WindowVerdict, baseline_from, bridge_from, carry_refusal,
                                      condition_name, refit, rejudge, screened_refit)
from gt_ident.online.prognosis import HealthSample, Prognosis, PrognosisConfig, prognose
from gt_ident.online.streams import record_controllers
from gt_unit.profile import UnitProfile

__all__ = ["Carry", "Judgement", "MonitorSettings", "MonitorUnit", "Note", "Reference", "ValveMonitor", "record_baseline",
           "valve_status",
           "OK", "WARN", "ERROR"]

#: /diagnostics levels (the values of diagnostic_msgs/DiagnosticStatus).
OK, WARN, ERROR = b"\x00", b"\x01", b"\x02"


@dataclass(frozen=True)
class MonitorUnit:
    """What the monitor needs of the unit: its sample period, the known loop whose f0 gives references their
    valve-position axis (None: no axis), the fit settings (their u range bounds the comparison) and the
    valve map's u range and confidence level references are made with."""

    sample_period_s: float
    loop: KnownLoop | None
    cfg: HammersteinConfig
    u_range: tuple[float, float] | None = None
    confidence: float = 0.95

    @staticmethod
    def of(profile: UnitProfile, loop: KnownLoop | None = None, cfg: HammersteinConfig | None = None) -> "MonitorUnit":
        """The unit as its profile describes it (as `online.baseline.profile_baseline` makes a baseline)."""
        from gt_ident.hammerstein import hammerstein_config, known_loop

        return MonitorUnit(profile.sample_period_s, known_loop(profile) if loop is None else loop,
                           hammerstein_config(profile) if cfg is None else cfg, profile.valve_map.u_range,
                           profile.identification.confidence)


@dataclass(frozen=True)
class MonitorSettings:
    """The node's parameters of the monitor (``tau``, ``bridge_max_gap_s``, ``auto_baseline``,
    ``trend_max_windows``); the same for the offline tools."""

    tau: float
    bridge_max_gap_s: float = 1800.0
    auto_baseline: bool = False
    trend_max_windows: int = 400


@dataclass(frozen=True)
class Note:
    """A line to log: ``level`` "info", "warn" or "error"; ``throttled`` for a failure that repeats (the node
    logs those once a minute)."""

    level: str
    text: str
    throttled: bool = False


@dataclass(frozen=True)
class Reference:
    """What a window is fitted against: the baselines (None before a baseline is set) and the series'
    generation (a baseline installed while the window is fitted makes its verdict another series')."""

    baselines: BaselineSet | None
    generation: int


@dataclass(frozen=True)
class Judgement:
    """A window judged: the verdict to publish, the trend sample it added (None: not judged, or another
    series'), whether it set the baseline (``auto_baseline``) and what to log, in order."""

    result: WindowVerdict
    sample: HealthSample | None
    baseline_set: bool
    notes: tuple[Note, ...]


@dataclass(frozen=True)
class Carry:
    """What carries a reference from one record to the next: the references carried to other outer-loop
    conditions and the last judged window with its signal-time span (None: none yet)."""

    bridges: tuple[ValveBaseline, ...] = ()
    last_judged: WindowVerdict | None = None
    span_s: tuple[float, float] | None = None


def record_baseline(data: Any, profile: UnitProfile, length: int, hop: int, tau: float, validate_fraction: float
                    ) -> tuple[ValveBaseline, WindowVerdict, Any]:
    """`online.baseline.fit_baseline` of a record (`gt_ident.data.UnitData`) that holds the outer loop: each
    window fitted with the controllers published up to its end (`ValveMonitor.assess`), so the baseline is
    keyed by the condition it was taken under; a record without the outer loop goes to `fit_baseline` itself."""
    from gt_ident.data import hammerstein_windows
    from gt_ident.online.baseline import fit_baseline

    if not data.outer:
        return fit_baseline(data, profile, length, hop, tau, validate_fraction)
    unit, reasons = MonitorUnit.of(profile), []
    for dw in hammerstein_windows(data, profile, length, hop):
        mon = ValveMonitor(unit, MonitorSettings(tau=tau))
        r = mon.assess(dw, validate_fraction).result
        if r.fit is not None:
            return mon.make_baseline(r), r, dw
        reasons.append(f"t {dw.t_start:.6g}..{dw.t_end:.6g} s: {r.reason}")
    if not reasons:
        reasons.append(f"no gap-free stretch of {length} samples (longest {data.longest_segment})")
    raise IdentificationError(f"{data.source}: no valid baseline window: " + "; ".join(reasons[:5]))


def verdict_note(r: WindowVerdict) -> Note:
    """The log line of a published window: error for a FAULT, warn for INVALID, info otherwise."""
    text = f"window {r.start}..{r.end}: {r.verdict.value} ({r.reason}); fit {r.fit_pct:.1f} %, {r.seconds:.2f} s"
    level = {Verdict.FAULT: "error", Verdict.INVALID: "warn"}.get(r.verdict, "info")
    return Note(level, text)


def valve_status(r: WindowVerdict | None, off: str, collecting: str) -> tuple[bytes, str]:
    """The /diagnostics level and message of the valve (before the trend's warning): WARN with ``off`` when
    chapter 3 cannot run, OK ``collecting`` before the first window, then by the last window's verdict."""
    if off:
        return WARN, f"no valve monitoring: {off}"
    if r is None:
        return OK, collecting
    if r.verdict == Verdict.FAULT:
        return ERROR, f"fuel valve fault: {r.reason}"
    if r.verdict == Verdict.INVALID:
        return WARN, f"no model from window {r.start}..{r.end}: {r.reason}"
    if r.verdict == Verdict.NO_BASELINE:
        return OK, "model identified; no healthy baseline set"
    return OK, f"valve healthy: {r.reason}"


class ValveMonitor:
    """The valve-monitoring policy of one unit (see the module docstring)."""

    def __init__(self, unit: MonitorUnit, settings: MonitorSettings, baseline_file: Path | None = None) -> None:
        self.unit, self.settings, self.baseline_file = unit, settings, baseline_file
        self._lock = threading.RLock()
        self._root: ValveBaseline | None = None
        self.note = "none"                                 # where the baseline came from
        self._bridges: dict[str, ValveBaseline] = {}       # outer-loop condition -> reference carried to it
        self._last_judged: tuple[WindowVerdict, tuple[float, float]] | None = None
        self._unmonitored: set[str] = set()                # conditions warned to have no reference
        self._trend: collections.deque[HealthSample] = collections.deque(maxlen=settings.trend_max_windows)
        self._generation = 0
        self.prognosis: Prognosis | None = None
        self.trend_stale = False                           # the prognosis must be computed again
        self.last_result: WindowVerdict | None = None
        self.last_valid: WindowVerdict | None = None
        self._last_valid_span: tuple[float, float] | None = None
        self.windows_done = 0

    # -- state ---------------------------------------------------------------------------------------
    @property
    def baseline(self) -> ValveBaseline | None:
        return self._root

    @property
    def bridges(self) -> dict[str, ValveBaseline]:
        with self._lock:
            return dict(self._bridges)

    @property
    def generation(self) -> int:
        return self._generation

    @property
    def last_judged(self) -> WindowVerdict | None:
        with self._lock:
            return None if self._last_judged is None else self._last_judged[0]

    def reference(self) -> Reference:
        with self._lock:
            base = None if self._root is None else BaselineSet(self._root, tuple(self._bridges.values()))
            return Reference(base, self._generation)

    def configure(self, settings: MonitorSettings) -> None:
        """New settings; a new ``trend_max_windows`` keeps the newest windows and asks for a new prognosis."""
        with self._lock:
            if settings.trend_max_windows != self._trend.maxlen:
                self._trend = collections.deque(self._trend, maxlen=settings.trend_max_windows)
            self.settings = settings

    def _folder(self) -> Path | None:
        return None if self.baseline_file is None else bridges_dir(self.baseline_file)

    def _span(self, r: WindowVerdict) -> tuple[float, float]:
        dt = self.unit.sample_period_s
        return r.start * dt, r.end * dt

    # -- baseline ------------------------------------------------------------------------------------
    def load(self) -> tuple[Note, ...]:
        """The baseline file, its carried references, last judged window and trend (a restart); nothing
        without a file. A refused file is an error note and no baseline."""
        path = self.baseline_file
        if path is None or not path.exists():
            return ()
        try:
            root = ValveBaseline.load(path)
        except (IdentificationError, KeyError, ValueError) as exc:
            self.note = f"file {path} refused: {exc}"
            return (Note("error", self.note),)
        folder = bridges_dir(path)
        bridges, refused = load_bridges(folder)
        notes = [Note("warn", f"carried reference refused: {why}") for why in refused]
        judged = load_judged(folder)
        samples, why = load_trend(folder)
        if why:
            notes.append(Note("warn", f"valve-health trend not restored: {why}"))
        with self._lock:
            self._root, self.note, self._bridges = root, f"loaded from {path}", bridges
            self._last_judged = None if judged is None else (judged, self._span(judged))
            self._trend.clear()
            self._trend.extend(samples)
            self.trend_stale = bool(samples)
            if bridges:
                self.note += f" (+{len(bridges)} reference(s) carried over to later outer-loop designs)"
        return tuple(notes)

    def make_baseline(self, r: WindowVerdict) -> ValveBaseline:
        """The healthy baseline of a window with a trusted model (IdentificationError otherwise)."""
        u = self.unit
        return baseline_from(r, self.settings.tau, u.loop, u_range=u.u_range, confidence=u.confidence)

    def set_baseline(self) -> tuple[bool, str]:
        """``~/set_baseline``: the newest window with a trusted model becomes the baseline; (done, message)."""
        with self._lock:
            r, span = self.last_valid, self._last_valid_span
        try:
            if r is None:
                raise IdentificationError("no valid Hammerstein model yet")
            base = self.make_baseline(r)
        except IdentificationError as exc:
            return False, f"baseline not set: {exc}"
        self.install(base, f"window {r.start}..{r.end}", (r, span or self._span(r)))
        return True, f"baseline set from {self.note}"

    def install(self, base: ValveBaseline, origin: str,
                source: tuple[WindowVerdict, tuple[float, float]] | None = None) -> Note:
        """A new healthy baseline (saved to the baseline file): a new series, nothing carried from the old.
        ``source`` (the window the baseline was made from, with its signal-time span) is then the last
        judged window, compared with its own baseline (|dPsi| 0 inside its band), so an outer-loop
        redesign right after the baseline window carries the reference from it."""
        path, note = self.baseline_file, origin
        if path is not None:
            base.save(path)
            note += f", saved to {path}"
        with self._lock:
            self._root, self.note = base, note
            self._bridges, self._last_judged, self._unmonitored = {}, None, set()
            self._trend.clear()
            self.prognosis, self.trend_stale = None, False
            self._generation += 1
        folder = self._folder()
        if folder is not None and folder.is_dir():
            for p in folder.iterdir():
                if p.is_file() and not p.is_symlink():
                    p.unlink(missing_ok=True)
        if source is not None:
            note += self._remember_source(base, *source)
        return Note("info", f"healthy baseline: {note}")

    def _remember_source(self, base: ValveBaseline, r: WindowVerdict, span: tuple[float, float]) -> str:
        u = self.unit
        own = rejudge(r, base, u.loop, u.cfg)
        if own.health is None:
            return f"; its window is not a reference to carry: {own.reason}"
        exc = self._keep_judged(own, span)
        return "" if exc is None else f"; its window not saved as the last judged one: {exc}"

    def _keep_judged(self, r: WindowVerdict, span: tuple[float, float]) -> OSError | None:
        """Remember ``r`` (over ``span``) as the last judged window and save it into the folder, if there is
        one; the OSError of that save, None when it is saved or there is no folder."""
        with self._lock:
            self._last_judged = (r, span)
        folder = self._folder()
        if folder is None:
            return None
        try:
            save_judged(folder, r)
        except OSError as exc:
            return exc
        return None

    # -- a window ------------------------------------------------------------------------------------
    def judge(self, r: WindowVerdict, t: float, generation: int | None = None,
              span_s: tuple[float, float] | None = None) -> Judgement:
        """Window result ``r`` (fitted against `reference` of ``generation``, default the current one) at
        trend time ``t`` [s] and signal time ``span_s`` -> its `Judgement` (see the module docstring)."""
        gen = self._generation if generation is None else generation
        span = self._span(r) if span_s is None else (float(span_s[0]), float(span_s[1]))
        r, notes = self._carry(r, span)
        with self._lock:
            self.last_result = r
            self.windows_done += 1
            if r.fit is not None:
                self.last_valid, self._last_valid_span = r, span
            auto = self.settings.auto_baseline and self._root is None
        sample = HealthSample.of_window(t, r.verdict.value, r.health)
        if sample is not None:
            added, note = self._add_to_trend(sample, gen)
            notes += [note] if note else []
            sample = sample if added else None
        baseline_set = False
        if auto and r.fit is not None:
            try:
                notes.append(self.install(self.make_baseline(r), f"auto, window {r.start}..{r.end}", (r, span)))
                baseline_set = True
            except IdentificationError as exc:
                notes.append(Note("warn", f"auto baseline failed: {exc}"))
        notes += [Note("warn", f"window {r.start}..{r.end}: {w}") for w in r.warnings]
        return Judgement(r, sample, baseline_set, tuple(notes) + (verdict_note(r),))

    def assess(self, dw: Any, validate_fraction: float, outer: Sequence[OuterFuelPath] = (),
               screen: bool = False) -> Judgement:
        """One window of a record (`gt_ident.data.DataWindow`: ``window``, ``t_start``, ``t_end`` [s]) fitted
        against `reference` (`refit`, behind the excitation screen with ``screen``; ``outer``: the outer-loop
        controllers published around it) and judged at its middle, its gap measured on the record's time: the
        offline tools' path, the node's verdict for the same windows."""
        ref, u = self.reference(), self.unit
        outer, refused = (tuple(outer), ()) if outer else record_controllers(getattr(dw, "controllers", ()))
        fit = screened_refit if screen else refit
        r = fit(dw.window, u.sample_period_s, u.loop, u.cfg, ref.baselines, validate_fraction, outer=outer)
        if refused and r.verdict is Verdict.INVALID:
            r = dataclasses.replace(r, reason=f"{r.reason}; {'; '.join(refused)}")
        return self.judge(r, 0.5 * (dw.t_start + dw.t_end), ref.generation, span_s=(dw.t_start, dw.t_end))

    def carry(self) -> Carry:
        """What the next record needs to carry a reference on (see `Carry`)."""
        with self._lock:
            last = self._last_judged
            return Carry(tuple(self._bridges.values()), None if last is None else last[0],
                         None if last is None else last[1])

    def resume(self, c: Carry) -> None:
        """Go on from where another monitor of the same baseline left a record (`carry`)."""
        with self._lock:
            self._bridges = {b.outer_loop: b for b in c.bridges}
            self._last_judged = None if c.last_judged is None or c.span_s is None else (c.last_judged, c.span_s)

    def _carry(self, r: WindowVerdict, span: tuple[float, float]) -> tuple[WindowVerdict, list[Note]]:
        """Carry a reference to ``r``'s condition if it needs one; remember (and save) a judged window."""
        with self._lock:
            root, last = self._root, self._last_judged
        notes: list[Note] = []
        if r.health is None and r.fit is not None and root is not None:
            r, notes = self._bridge_to(r, span, last)
        if r.health is not None:
            exc = self._keep_judged(r, span)
            if exc is not None:
                notes.append(Note("warn", f"last judged window not saved: {exc}", True))
        return r, notes

    def _bridge_to(self, r: WindowVerdict, span: tuple[float, float],
                   last: tuple[WindowVerdict, tuple[float, float]] | None) -> tuple[WindowVerdict, list[Note]]:
        prev = None if last is None else last[0]
        gap_s = None if last is None else max(0.0, span[0] - last[1][1])
        why = carry_refusal(prev, r, self.unit.sample_period_s, self.settings.bridge_max_gap_s, gap_s=gap_s)
        notes: list[Note] = []
        with self._lock:
            first = prev is not None and r.outer_loop not in self._unmonitored
            if why and first:
                self._unmonitored.add(r.outer_loop)
        if why and first:
            notes.append(Note("warn", f"valve health not monitored under {condition_name(r.outer_loop)}: {why}"))
        if not why:
            u = self.unit
            try:
                bridge = bridge_from(prev, r, self.settings.tau, u.loop, u_range=u.u_range, confidence=u.confidence)
            except IdentificationError as exc:
                why = f"reference not carried over: {exc}"
            else:
                notes.append(self._install_bridge(bridge, prev))
                return rejudge(r, bridge, u.loop, u.cfg), notes
        return dataclasses.replace(r, reason=f"{r.reason}; {why}"), notes

    def _install_bridge(self, bridge: ValveBaseline, last: WindowVerdict) -> Note:
        note, folder = "", self._folder()
        if folder is not None:
            try:
                note = f", saved to {save_bridge(folder, bridge)}"
            except (OSError, IdentificationError) as exc:
                note = f", not saved: {exc}"
        with self._lock:
            self._bridges[bridge.outer_loop] = bridge
        return Note("info", f"outer loop redesigned ({bridge.bridged_from or 'none'} -> {bridge.outer_loop}): "
                            f"valve-health reference carried over from window {last.start}..{last.end} "
                            f"(carried max |dPsi| {bridge.carried_max:.4f}, scale {bridge.carried_scale:.3f}){note}")

    # -- the trend -----------------------------------------------------------------------------------
    def _add_to_trend(self, sample: HealthSample, gen: int) -> tuple[bool, Note | None]:
        note = None
        with self._lock:
            if gen != self._generation:
                return False, None                         # judged against a baseline replaced since
            if self._trend and sample.t < self._trend[-1].t:
                note = Note("warn", f"valve-health trend restarted: window time {sample.t:.1f} s is before the "
                                    f"last one's {self._trend[-1].t:.1f} s (another clock)")
                self._trend.clear()
            self._trend.append(sample)
        return True, note

    @property
    def trend(self) -> tuple[HealthSample, ...]:
        with self._lock:
            return tuple(self._trend)

    @property
    def trend_maxlen(self) -> int | None:
        return self._trend.maxlen

    def trend_snapshot(self) -> tuple[int, tuple[HealthSample, ...]]:
        """(generation, the trend's windows) to compute the prognosis of; it is then no longer stale."""
        with self._lock:
            self.trend_stale = False
            return self._generation, tuple(self._trend)

    def set_prognosis(self, gen: int, prognosis: Prognosis | None) -> bool:
        """Keep the prognosis of series ``gen`` unless a new baseline came meanwhile (False then)."""
        with self._lock:
            if gen != self._generation:
                return False
            self.prognosis = prognosis
            return True

    def save_trend(self, gen: int, samples: Iterable[HealthSample]) -> Note | None:
        """Write series ``gen``'s windows next to the baseline file (none without one); a failure is a note."""
        folder = self._folder()
        if folder is None:
            return None
        try:
            written = save_trend(folder, tuple(samples))
        except OSError as exc:
            return Note("warn", f"valve-health trend not saved: {exc}", True)
        if gen != self._generation:                        # a new baseline while it was written: not its series
            written.unlink(missing_ok=True)
        return None

    def refresh_prognosis(self, call: Callable[..., Any], cfg: PrognosisConfig, save: bool) -> tuple[Note, ...]:
        """The prognosis of the trend's windows, run through ``call`` (the node's fit worker process), kept
        unless a new baseline came meanwhile; with ``save`` the windows are written too. A failure is a note."""
        gen, samples = self.trend_snapshot()
        prognosis, notes = None, []
        if samples:
            try:
                prognosis = call(prognose, samples, cfg)
            except Exception as exc:  # never let the trend end the worker; say why
                notes.append(Note("warn", f"valve-health trend not computed: {exc!r}", True))
        if self.set_prognosis(gen, prognosis) and save:
            note = self.save_trend(gen, samples)
            notes += [note] if note else []
        return tuple(notes)
