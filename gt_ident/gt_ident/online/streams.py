"""The ident node's live streams joined into windows (no ROS): which message field holds each role, the
chapter-3 window of TurbineSignals + Excitation + the outer-loop command applied at each sample, the COBRA
window of a whole 5.4 experiment, and the outer-loop controllers published.

The node reads a message's fields with the `Readers` made from the unit profile and hands the rows here;
whatever is complete comes back as windows (`gt_ident.windows.Window`), in index order.
"""
from __future__ import annotations

import collections
import datetime as dt_
import math
import threading
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from gt_ident.hammerstein import IdentificationError, OuterFuelPath
from gt_ident.online.decimate import DecimationError, RateRatio, rate_ratio, resample_window
from gt_ident.online.outer import ActiveSpans, OuterJoin
from gt_ident.online.pipeline import (COBRA_SIGNAL_COLUMNS, OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN, SIGNAL_COLUMNS,
                                      Verdict, WindowVerdict)
from gt_ident.windows import Interruption, Window, WindowBuffer
from gt_unit.profile import ProfileError, UnitProfile
from gt_unit.topics import EXCITATION_TOPIC, LIVE_NAMES, FieldReader, excitation_logged, reader

__all__ = ["ChapterThreeStream", "CobraStream", "Controllers", "Readers", "WindowTimes", "fuel_path_of",
           "interruption_reason", "put_newest", "readers", "record_controllers"]

#: Roles of the Hammerstein window (TurbineSignals) and of the COBRA window, in column order.
SIGNAL_ROLES = ("speed", "speed_ref", "fuel_command", "load_fraction")
COBRA_SIGNAL_ROLES = ("speed", "speed_ref", "t5", "t5_ref", "p2", "fuel_command", "vigv_command", "load_power",
                      "load_fraction")
COBRA_EXCITATION_ROLES = ("load_disturbance", "fuel_excitation", "vigv_excitation", "excitation_active")
COBRA_EXCITATION_COLUMNS = ("omega_d", "u_e1", "u_e2", "active")
#: The role of each chapter-3 column, for the reason of an interruption.
COLUMN_ROLES = {**dict(zip(SIGNAL_COLUMNS, SIGNAL_ROLES)), "r_e": "speed_excitation", "u_e1": "fuel_excitation",
                "outer_fuel": "outer-loop fuel", OUTER_MODE_COLUMN: "outer-loop mode",
                OUTER_VIGV_COLUMN: "outer-loop VIGV"}


class _Zero:
    """Reader of a role the unit does not log and that is 0 by definition (no load excitation, ...)."""

    def read(self, msg: Any) -> float:
        return 0.0


@dataclass(frozen=True)
class Readers:
    """Which field holds each role: the chapter-3 signals and excitation (name, reader), the COBRA signals and
    excitation (None: COBRA off, ``cobra_note`` says why), and why chapter 3 is off ("" when on)."""

    signals: tuple
    excitation: tuple[tuple[str, Any], ...]
    excitation_note: str
    chapter3_off: str
    ref_has_r_e: bool
    cobra: tuple[tuple, tuple] | None
    cobra_columns: tuple[str, ...]
    cobra_note: str

    @property
    def excitation_columns(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.excitation) + ("outer_fuel", OUTER_MODE_COLUMN, OUTER_VIGV_COLUMN)


def readers(prof: UnitProfile, message_of: Callable[[str], Any], live: Callable[[str], str]) -> Readers:
    """The readers of ``prof``'s roles; ``message_of(topic)`` is a message of that topic (its fields are
    checked: ProfileError naming a missing one), ``live(name)`` a topic as the node resolves it."""
    def checked(r: FieldReader) -> FieldReader:
        proto = message_of(r.topic)
        if not hasattr(proto, r.field) or r.field.startswith("_"):
            raise ProfileError(f"signals.{r.role}: {type(proto).__name__} on {r.topic} has no field {r.field!r}")
        return r

    sig = tuple(checked(reader(prof, r)) if r != "load_fraction" or prof.has(r) else _Zero() for r in SIGNAL_ROLES)
    exc, off = [], ""
    if excitation_logged(prof, "speed_excitation"):
        exc.append(("r_e", checked(reader(prof, "speed_excitation"))))
    elif not prof.speed_ref_includes_excitation:
        off = (f"the profile has neither speed_excitation on {live('excitation')} nor "
               "speed_ref with includes_excitation: true: no known excitation for chapter 3")
    if excitation_logged(prof, "fuel_excitation"):
        exc.append(("u_e1", checked(reader(prof, "fuel_excitation"))))
    note = ", ".join(f"{n} from {live(LIVE_NAMES[r.topic])}:{r.field}" for n, r in exc) or "in speed_ref only"
    cobra, cobra_note = None, "no experiment seen"
    r_e = [r for n, r in exc if n == "r_e"]
    try:
        csig = tuple(checked(reader(prof, r)) for r in COBRA_SIGNAL_ROLES)
        cex = []
        for r in COBRA_EXCITATION_ROLES:
            if not excitation_logged(prof, r):
                raise ProfileError(f"signals.{r}: not on {EXCITATION_TOPIC}")
            cex.append(checked(reader(prof, r)))
        cobra = (csig, tuple(cex + r_e))
    except ProfileError as exc_:
        cobra_note = f"off: the profile lacks what COBRA needs ({exc_})"
    return Readers(sig, tuple(exc), note, off, prof.speed_ref_includes_excitation, cobra,
                   COBRA_EXCITATION_COLUMNS + (("r_e",) if r_e else ()), cobra_note)


def _iso(t: float) -> str:
    return dt_.datetime.fromtimestamp(t, tz=dt_.timezone.utc).isoformat(timespec="milliseconds")


def interruption_reason(i: Interruption, when_s: float, plant_roles: frozenset[str] = frozenset()) -> str:
    """Why the window holding interruption ``i`` is INVALID: when (``when_s``, the stream's time of its first
    row [s]; NaN: unknown), what, and which samples. A non-finite value of a role the unit reads from its plant
    (``plant_roles``: `gt_unit.opcua.OpcUaSection.read`) is a value the plant marked bad (the bridge publishes
    it as NaN); of any other role, a missing value."""
    at = f" at {_iso(when_s)}" if math.isfinite(when_s) else ""
    span = f"sample {i.first}" if i.first == i.last else f"samples {i.first}..{i.last}"
    if i.kind == "gap":
        return (f"gap in the signals{at}: {span} never arrived ({i.last - i.first + 1}); a window never spans a "
                "gap, nothing is interpolated")
    roles = [COLUMN_ROLES.get(c, c) for c in i.columns]
    bad = [r for r in roles if r in plant_roles]
    missing = [r for r in roles if r not in plant_roles]
    parts = ([f"bad quality from the plant{at}: {', '.join(bad)}"] if bad else []) + (
        [f"no finite value{at}: {', '.join(missing)}"] if missing else [])
    return f"{'; '.join(parts)} ({span}); a window holding it is not fitted"


class ChapterThreeStream:
    """TurbineSignals rows, Excitation rows and outer-loop commands -> chapter-3 windows. The command
    answering sample k is applied at sample k + 1 (`online.outer.OuterJoin`); a unit that logs the set point
    without r_e gets r_e added to speed_ref in each window. What a window cannot use (a gap, a bad value:
    `gt_ident.windows.Interruption`) comes out of `interruptions` with its reason; ``plant_roles`` are the
    roles the unit reads from its plant over OPC UA (see `interruption_reason`)."""

    #: Signal stamps kept to date an interruption (the newest).
    STAMPS = 4096

    def __init__(self, rd: Readers, length: int, hop: int, plant_roles: frozenset[str] = frozenset()) -> None:
        self.buf = WindowBuffer(SIGNAL_COLUMNS, rd.excitation_columns, length, hop, max_pending=20000)
        # a command may reach the node well after its sample on a loaded, accelerated graph: wait up to 1000
        # samples before holding the previous one (bounded)
        self.outer = OuterJoin(max_wait=1000, rest=(0.0, 0.0, 0.0))
        self._has_exc, self._ref_has_r_e = bool(rd.excitation), rd.ref_has_r_e
        self._plant_roles = frozenset(plant_roles)
        self._stamps: collections.OrderedDict[int, float] = collections.OrderedDict()   # index -> stamp, newest last
        self._period = 0.0

    def interruptions(self) -> list[WindowVerdict]:
        """The interruptions since the last call, in order, each the INVALID verdict of the window that would
        have held it (from its ``window_start`` to its last row) with its reason (`interruption_reason`)."""
        return [WindowVerdict(i.window_start, i.last, Verdict.INVALID,
                              interruption_reason(i, self._when(i.first), self._plant_roles), None, None, math.nan, 0.0)
                for i in self.buf.interruptions()]

    def _when(self, k: int) -> float:
        """The stream's time of sample ``k``: its stamp; one period after the sample before it (the first
        missing sample of a gap: the source's clock after a gap may be another, e.g. a restarted plant's); else
        the newest stamp moved by the period."""
        if k in self._stamps:
            return self._stamps[k]
        if k - 1 in self._stamps:
            return self._stamps[k - 1] + self._period
        if not self._stamps:
            return math.nan
        j, t = next(reversed(self._stamps.items()))
        return t + (k - j) * self._period

    def signals(self, k: int, row: Sequence[float], stamp_s: float = math.nan, period_s: float = math.nan) -> list[Window]:
        """One TurbineSignals row of sample ``k``, stamped ``stamp_s`` [s] (the header), ``period_s`` apart."""
        if math.isfinite(stamp_s):
            self._stamps[k] = stamp_s
            self._stamps.move_to_end(k)
            while len(self._stamps) > self.STAMPS:
                self._stamps.popitem(last=False)
            self._period = period_s if math.isfinite(period_s) else self._period
        out = self.buf.add_primary(k, row)
        if not self._has_exc:     # nothing logged on /gt/excitation: the signals carry the whole row
            out += self._secondary(self.outer.sample(k, ()))
        return self._finish(out)

    def excitation(self, k: int, row: Sequence[float]) -> list[Window]:
        return self._finish(self._secondary(self.outer.sample(k, row))) if self._has_exc else []

    def command(self, k: int, fuel: float, active: bool, vigv: float) -> list[Window]:
        return self._finish(self._secondary(self.outer.command(k, (fuel, 1.0 if active else 0.0, vigv))))

    def _secondary(self, rows: list) -> list[Window]:
        out: list[Window] = []
        for k, row, (fuel, active, vigv) in rows:
            out += self.buf.add_secondary(k, [*row, fuel, active, vigv])
        return out

    def _finish(self, wins: list[Window]) -> list[Window]:
        if self._ref_has_r_e:
            return wins
        out = []
        for w in wins:
            if "r_e" in w.columns:   # the unit logs the set point: add r_e
                data = w.data.copy()
                data[:, w.columns.index("speed_ref")] += w["r_e"]
                w = Window(w.start, w.columns, data)
            out.append(w)
        return out


class CobraStream:
    """The COBRA window: a whole 5.4 experiment, not one the outer loop was ACTIVE in, low-passed and
    resampled to the model period (`online.decimate`). ``note`` says what happened last."""

    def __init__(self, rd: Readers, n_model: int, model_dt: float) -> None:
        self.columns, self.n_model, self.param_dt = rd.cobra_columns, int(n_model), float(model_dt)
        self.note = rd.cobra_note
        self.buf: WindowBuffer | None = None           # made at the first sample: its length needs the rate
        self.ratio: RateRatio | None = None
        self.model_dt = 0.0
        self.active_spans = ActiveSpans()
        self._exp_active = False

    def setup(self, dt: float) -> str:
        """A window at the signal rate ``dt`` long enough for ``n_model`` samples at the model period; the
        log line, or "" with ``note`` set when the rates do not fit (COBRA off)."""
        model_dt = self.param_dt if self.param_dt > 0 else dt
        try:
            self.ratio = rate_ratio(dt, model_dt)
        except DecimationError as exc:
            self.note = f"COBRA off: {exc}"
            return ""
        n = self.ratio.input_length(self.n_model)
        self.buf = WindowBuffer(COBRA_SIGNAL_COLUMNS, self.columns, n, n, max_pending=20000)
        self.model_dt = model_dt
        return (f"COBRA at {model_dt:g} s on the {dt:g} s stream: windows of {n} samples -> {self.n_model} "
                f"(anti-alias low-pass, ratio {self.ratio.down}/{self.ratio.up})")

    def split(self) -> None:
        if self.buf is not None:
            self.buf.split()

    def signals(self, k: int, row: Sequence[float]) -> tuple[list[Window], str]:
        return self._experiments(self.buf.add_primary(k, row)) if self.buf is not None else ([], "")

    def excitation(self, k: int, row: Sequence[float]) -> tuple[list[Window], str]:
        if self.buf is None:
            return [], ""
        active = row[3] > 0.5
        if active != self._exp_active:   # an experiment starts or stops: a COBRA window never spans it
            self._exp_active = active
            self.buf.split()
        return self._experiments(self.buf.add_secondary(k, row))

    def _experiments(self, wins: list[Window]) -> tuple[list[Window], str]:
        """The resampled windows of whole experiments, and a warning for one refused for the outer loop."""
        out, warn = [], ""
        for w in wins:
            if self.ratio is None or not np.all(w["active"] > 0.5):
                continue                      # only whole experiments go to the worker
            if min(np.ptp(w["omega_d"]), np.ptp(w["u_e1"]), np.ptp(w["u_e2"])) == 0.0:
                self.note = f"window {w.start}..{w.end}: not a 5.4 experiment (no load/control excitation)"
                continue
            span = self.active_spans.overlaps(w.start - 1, w.end)   # command k is applied at sample k + 1
            if span is not None:
                self.note = warn = (f"window {w.start}..{w.end}: the outer loop was ACTIVE in it (samples "
                                    f"{span[0] + 1}..{span[1] + 1}); a 5.4 experiment identifies the plant under "
                                    "the existing controllers only: not identified")
                continue
            try:   # anti-alias low-pass and resample to the COBRA period (a copy: cheap next to the fit)
                out.append(resample_window(w, self.ratio, self.n_model, hold=("active",)))
            except DecimationError as exc:
                self.note = f"window {w.start}..{w.end}: {exc}"
        return out, warn


def fuel_path_of(m: Any) -> OuterFuelPath:
    """The fuel path of an OuterController message (IdentificationError / ValueError if malformed)."""
    a = np.asarray(m.a, dtype=float).reshape(m.n_x, m.n_x) if m.n_x else np.zeros((0, 0))
    return OuterFuelPath(a=a, b=list(m.b), c=list(m.c), d=m.d, y_bar=m.y_bar, w_y=m.w_y, gain=m.fuel_gain, dt=m.dt,
                         u_min=m.u_min, u_max=m.u_max, rate_max=m.rate_max, sample_index=m.sample_index,
                         design_id=m.design_id, point_id=m.point_id, hold_factor=m.hold_factor,
                         vigv_min=m.vigv_min, vigv_max=m.vigv_max, vigv_rate_max=m.vigv_rate_max,
                         vigv_gain=m.vigv_gain)


class Controllers:
    """The outer-loop controllers published (the newest ``keep``), and how many were refused."""

    def __init__(self, keep: int = 64) -> None:
        self._paths: collections.deque[OuterFuelPath] = collections.deque(maxlen=keep)
        self._lock = threading.Lock()
        self.refused = 0

    def add(self, m: Any) -> str:
        """One OuterController message; why it was refused ("" if kept). A controller acting before the
        newest known one means the stream restarted: the older ones no longer apply."""
        try:
            path = fuel_path_of(m)
        except (IdentificationError, ValueError) as exc:
            self.refused += 1
            return f"OuterController from sample {m.sample_index} refused: {exc}"
        with self._lock:
            if self._paths and path.sample_index < self._paths[-1].sample_index:
                self._paths.clear()
            self._paths.append(path)
        return ""

    def snapshot(self) -> tuple[OuterFuelPath, ...]:
        with self._lock:
            return tuple(self._paths)

    def __len__(self) -> int:
        return len(self._paths)


def record_controllers(published: Sequence[Any], keep: int = 64) -> tuple[tuple[OuterFuelPath, ...], tuple[str, ...]]:
    """The controllers a record's OuterController messages (``published``: `gt_ident.data.DataWindow.controllers`,
    in time order, each with ``message`` or its decoding ``error``) leave the node with (`Controllers`: a
    restart drops the older ones, the newest ``keep``), and why the others were refused."""
    known, refused = Controllers(keep), []
    for p in published:
        why = f"OuterController refused: {p.error}" if p.message is None else _add(known, p.message)
        if why:
            refused.append(why)
    return known.snapshot(), tuple(refused)


def _add(known: Controllers, m: Any) -> str:
    """`Controllers.add` of a message read from a record: a field missing or of the wrong kind is a reason too."""
    try:
        return known.add(m)
    except (AttributeError, TypeError) as exc:
        known.refused += 1
        return f"OuterController from sample {getattr(m, 'sample_index', '?')} refused: {exc}"


def finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


class WindowTimes:
    """The trend's time of each window: its middle on the node clock (its last sample arrived ``now``); a
    slowly growing deposit is what the window saw on average, i.e. at its middle. The newest ``keep``."""

    def __init__(self, keep: int = 64) -> None:
        self._t: dict[int, float] = {}
        self._keep, self._lock = keep, threading.Lock()

    def note(self, w: Window, now: float, dt: float) -> None:
        with self._lock:
            self._t[w.start] = now - 0.5 * (w.data.shape[0] - 1) * dt
            while len(self._t) > self._keep:
                self._t.pop(next(iter(self._t)))

    def pop(self, start: int, default: float) -> float:
        with self._lock:
            return self._t.pop(start, default)


def put_newest(q: Any, item: Any, drop_oldest: bool) -> int:
    """Put without blocking (``q`` a queue.Queue); when full keep the newest (``drop_oldest``) or skip this one.
    Returns the number of items skipped (0 or 1)."""
    import queue

    try:
        q.put_nowait(item)
        return 0
    except queue.Full:
        if not drop_oldest:
            return 1
    try:
        q.get_nowait()
        skipped = 1
    except queue.Empty:
        skipped = 0
    q.put_nowait(item)
    return skipped
