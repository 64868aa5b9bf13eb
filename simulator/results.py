"""Tidy time-series results of a simulation run: signals with units, mode switches and shift phases.

A :class:`Results` holds one time vector ``time`` [s] and any number of named 1-D signals of the
same length, each with a unit string and an optional description, plus the discrete events of a
hybrid simulation (:class:`ModeSwitch`), the shift phases (:class:`Phase`: ``PREP``, ``TORQUE``,
``SPEED``, ``REINST``) and free JSON-like ``metadata`` (scenario, controller, solver counts ...).

The simulator collects samples with a :class:`ResultsBuilder` (amortised O(1) appends into a
preallocated, geometrically grown array) and calls :meth:`ResultsBuilder.build` at the end.

Time must be non-decreasing; repeated time stamps are allowed, since a hybrid simulator records
the state just before and just after an event at the same instant.

File formats
------------
CSV (:meth:`Results.to_csv` / :meth:`Results.from_csv`), UTF-8, comma separated::

    # bondshift-results 1
    # {"descriptions": {...}, "dtypes": {...}, "metadata": {...}, "mode_switches": [...], "phases": [...]}
    time,a_vehicle,tau_out
    s,m/s^2,N*m
    0.0,0.0,312.5
    ...

Line 1 is a format tag, line 2 a one-line JSON document with everything that is not a sample;
both start with ``#``.  Then two header rows: the column names and their units (the second
header row), then one row per sample.  Floats are written as the shortest decimal string that
reads back to the same IEEE double, so a round trip is exact.  Other tools can read the table
with ``pandas.read_csv(path, comment="#", header=[0, 1])``.

Parquet (:meth:`Results.to_parquet` / :meth:`Results.from_parquet`, needs ``pyarrow``): one
column per signal after ``time``, in their native dtypes; each field carries ``{"unit": ...}``
field metadata, and the schema metadata key ``bondshift`` holds the same JSON document as the
CSV line 2 plus ``"units"``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "PHASE_NAMES",
    "TIME",
    "InvalidTimeError",
    "MissingSignalError",
    "ModeSwitch",
    "Phase",
    "Results",
    "ResultsBuilder",
    "ResultsError",
    "ResultsFormatError",
    "SignalLengthError",
    "UnknownSignalError",
    "interpolate",
]

TIME = "time"
"""Name (and CSV/Parquet column) of the time axis; reserved, no signal may use it."""

PHASE_NAMES = ("PREP", "TORQUE", "SPEED", "REINST")
"""Shift phases in their usual order for an upshift: filling/preparation, torque transfer,
speed (inertia) phase, torque reinstatement.  :class:`Phase` accepts other names too."""

_CSV_TAG = "# bondshift-results 1"
_PARQUET_KEY = b"bondshift"
_FORBIDDEN_NAME_CHARS = frozenset(',"\r\n')


# ---------------------------------------------------------------------------------------------
# errors
# ---------------------------------------------------------------------------------------------


class ResultsError(ValueError):
    """Base class of every error raised by :mod:`simulator.results` (a ``ValueError``)."""


class SignalLengthError(ResultsError):
    """A signal's length differs from the time vector's, or a row has the wrong width."""

    def __init__(self, message: str, signal: str | None = None) -> None:
        super().__init__(message)
        self.signal = signal


class UnknownSignalError(ResultsError, KeyError):
    """A signal name that the results (or builder) do not have; also a ``KeyError``."""

    def __init__(self, signal: str, known: Iterable[str] = (), message: str | None = None) -> None:
        known = list(known)
        shown = ", ".join(known[:20]) + (f", ... ({len(known)} in all)" if len(known) > 20 else "")
        hint = f"; known signals: {shown}" if known else ""
        super().__init__(f"{message or f'unknown signal {signal!r}'}{hint}")
        self.signal = signal

    def __str__(self) -> str:  # KeyError would quote the whole message
        return str(self.args[0])


class MissingSignalError(ResultsError):
    """A row given to :meth:`ResultsBuilder.append` lacks a declared signal."""

    def __init__(self, signals: Sequence[str]) -> None:
        super().__init__(f"missing value for signal(s) {', '.join(repr(s) for s in signals)}")
        self.signal = signals[0] if signals else None
        self.signals = tuple(signals)


class InvalidTimeError(ResultsError):
    """The time vector is not 1-D, not finite, or decreases."""


class ResultsFormatError(ResultsError):
    """A file is not a bondshift results file, or values cannot be written to one."""


# ---------------------------------------------------------------------------------------------
# events
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ModeSwitch:
    """A discrete mode change of one shift element during the simulation.

    Parameters
    ----------
    time : float
        Instant of the switch [s].
    element : str
        The shift element, e.g. ``"Cl1"``.
    old, new : str
        Mode before and after, e.g. ``"slipping"`` and ``"locked"``.
    reason : str
        Why it switched, e.g. ``"slip zero crossing"`` or ``"torque exceeds capacity"``.
    """

    time: float
    element: str
    old: str
    new: str
    reason: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "time", float(self.time))

    def as_dict(self) -> dict[str, Any]:
        """The switch as a JSON-ready dict."""
        return {"time": self.time, "element": self.element, "old": self.old, "new": self.new, "reason": self.reason}


@dataclass(frozen=True)
class Phase:
    """A shift phase ``[start, end]`` [s], e.g. ``Phase("TORQUE", 1.20, 1.45)``.

    Raises
    ------
    ResultsError
        If ``end < start`` or either is not finite.
    """

    name: str
    start: float
    end: float

    def __post_init__(self) -> None:
        start, end = float(self.start), float(self.end)
        if not (math.isfinite(start) and math.isfinite(end)):
            raise ResultsError(f"phase {self.name!r} has a non-finite bound [{start}, {end}]")
        if end < start:
            raise ResultsError(f"phase {self.name!r} ends before it starts: [{start}, {end}]")
        object.__setattr__(self, "start", start)
        object.__setattr__(self, "end", end)

    @property
    def duration(self) -> float:
        """``end - start`` [s]."""
        return self.end - self.start

    def as_dict(self) -> dict[str, Any]:
        """The phase as a JSON-ready dict."""
        return {"name": self.name, "start": self.start, "end": self.end}


# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def _check_name(name: object, what: str = "signal") -> str:
    if not isinstance(name, str) or not name or name != name.strip():
        raise ResultsError(f"{what} name must be a non-empty string without surrounding blanks, got {name!r}")
    if _FORBIDDEN_NAME_CHARS.intersection(name):
        raise ResultsError(f"{what} name {name!r} must not contain commas, double quotes or line breaks")
    if name == TIME and what == "signal":
        raise ResultsError(f"{TIME!r} is reserved for the time axis and cannot be a signal name")
    return name


def _check_unit(name: str, unit: object) -> str:
    if not isinstance(unit, str) or _FORBIDDEN_NAME_CHARS.intersection(unit):
        raise ResultsError(f"unit of signal {name!r} must be a string without commas, quotes or line breaks")
    return unit


def _as_time(time: object) -> np.ndarray:
    t = np.array(time, dtype=float)  # a copy: the caller's array stays theirs
    if t.ndim != 1:
        raise InvalidTimeError(f"time must be 1-D, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InvalidTimeError("time contains NaN or infinite values")
    if t.size > 1:
        d = np.diff(t)
        if np.any(d < 0):
            i = int(np.argmax(d < 0))
            raise InvalidTimeError(f"time decreases at sample {i + 1}: {t[i]!r} -> {t[i + 1]!r}")
    t.flags.writeable = False
    return t


def _as_signal(name: str, values: object, n: int) -> np.ndarray:
    a = np.array(values)
    if a.dtype.kind not in "biuf":
        if a.dtype.kind == "O":
            try:
                a = a.astype(float)
            except (TypeError, ValueError):
                raise ResultsError(f"signal {name!r} is not numeric (dtype {a.dtype})") from None
        else:
            raise ResultsError(f"signal {name!r} is not numeric (dtype {a.dtype})")
    if a.ndim != 1:
        raise SignalLengthError(f"signal {name!r} must be 1-D, got shape {a.shape}", name)
    if a.shape[0] != n:
        raise SignalLengthError(f"signal {name!r} has {a.shape[0]} samples but time has {n}", name)
    a.flags.writeable = False
    return a


def _as_mode_switch(s: Any) -> ModeSwitch:
    """A ModeSwitch from a ModeSwitch, a dict, or any object with the same attributes."""
    if isinstance(s, ModeSwitch):
        return s
    if isinstance(s, Mapping):
        return ModeSwitch(**s)
    try:
        return ModeSwitch(s.time, s.element, s.old, s.new, getattr(s, "reason", ""))
    except AttributeError:
        raise ResultsError(f"mode_switches must hold ModeSwitch-like objects, got {type(s).__name__}") from None


def _as_phase(p: Any) -> Phase:
    """A Phase from a Phase, a dict or a ``(name, start, end)`` tuple."""
    if isinstance(p, Phase):
        return p
    if isinstance(p, Mapping):
        return Phase(**p)
    if isinstance(p, tuple | list) and len(p) == 3:
        return Phase(*p)
    raise ResultsError(f"phases must hold Phase objects or (name, start, end), got {p!r}")


def interpolate(time: Any, values: Any, grid: Any, *, side: str = "right") -> np.ndarray:
    """Piecewise-linear interpolation of ``values(time)`` at ``grid``, continuous from one side at events.

    Unlike ``numpy.interp`` this accepts repeated instants in ``time`` (a jump at an event): a
    grid point before the event interpolates towards the pre-event sample, one after it uses the
    post-event samples, and one exactly at it takes the post-event value (``side="right"``) or
    the pre-event value (``side="left"``).  Outside the record the end values are held.
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(values, dtype=float)
    g = np.asarray(grid, dtype=float)
    if t.size == 0:
        raise ResultsError("cannot interpolate an empty record")
    if side not in ("left", "right"):
        raise ResultsError(f"side must be 'left' or 'right', got {side!r}")
    i = np.searchsorted(t, g, side=side) - 1
    inside = (i >= 0) & (i < t.size - 1)
    out = np.where(i < 0, y[0], y[-1]).astype(float)
    k = i[inside]
    frac = (g[inside] - t[k]) / (t[k + 1] - t[k])
    out[inside] = y[k] + frac * (y[k + 1] - y[k])
    return out


def _jsonable(value: Any, where: str) -> Any:
    """``value`` with numpy scalars/arrays and tuples turned into JSON types, or a ResultsFormatError."""
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ResultsFormatError(f"{where}: key {k!r} is not a string")
            out[k] = _jsonable(v, f"{where}[{k!r}]")
        return out
    if isinstance(value, list | tuple):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise ResultsFormatError(f"{where}: {type(value).__name__} value {value!r} cannot be stored as JSON")


def _format_column(a: np.ndarray) -> list[str]:
    if a.dtype.kind == "b":
        return ["1" if v else "0" for v in a.tolist()]
    if a.dtype.kind in "iu":
        return [str(v) for v in a.tolist()]
    return [repr(v) for v in a.astype(float).tolist()]  # shortest round-trip decimal


# ---------------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Results:
    """Time series of one simulation run, immutable once built.

    Parameters
    ----------
    time : array_like, shape (n,)
        Sample instants [s], non-decreasing (repeated instants allowed at events).
    signals : mapping of str to array_like, each shape (n,)
        Numeric signals (float, int or bool), in a stable order (the mapping's).
    units : mapping of str to str, optional
        Unit of each signal, e.g. ``"N*m"``; missing ones are ``""`` (dimensionless / unknown).
    descriptions : mapping of str to str, optional
        Free text per signal.
    mode_switches : iterable of ModeSwitch, optional
        Also dicts or objects with ``time, element, old, new[, reason]`` attributes (converted).
    phases : iterable of Phase, optional
        Also dicts or ``(name, start, end)`` tuples (converted).
    metadata : mapping, optional
        JSON-like values (str, numbers, bool, None, lists, dicts) if the results are to be saved.

    Raises
    ------
    InvalidTimeError
        ``time`` not 1-D, not finite or decreasing.
    SignalLengthError
        A signal's length differs from ``time``'s (the message names the signal).
    UnknownSignalError
        ``units`` or ``descriptions`` name a signal that is not in ``signals``.
    ResultsError
        A bad name or unit, a non-numeric signal.

    Notes
    -----
    Arrays are copied and made read-only; the containers are replaced by fresh dicts and tuples.
    Equality is by identity; use :meth:`equals` to compare contents.
    """

    time: np.ndarray
    signals: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    descriptions: dict[str, str] = field(default_factory=dict)
    mode_switches: tuple[ModeSwitch, ...] = ()
    phases: tuple[Phase, ...] = ()
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = _as_time(self.time)
        signals = {}
        for name, values in dict(self.signals).items():
            _check_name(name)
            signals[name] = _as_signal(name, values, t.shape[0])
        units = dict(self.units or {})
        units.pop(TIME, None)
        for name, unit in units.items():
            if name not in signals:
                raise UnknownSignalError(name, signals)
            _check_unit(name, unit)
        descriptions = dict(self.descriptions or {})
        for name, text in descriptions.items():
            if name not in signals and name != TIME:
                raise UnknownSignalError(name, signals)
            if not isinstance(text, str):
                raise ResultsError(f"description of signal {name!r} must be a string")
        switches = tuple(_as_mode_switch(s) for s in self.mode_switches or ())
        phases = tuple(_as_phase(p) for p in self.phases or ())
        object.__setattr__(self, "time", t)
        object.__setattr__(self, "signals", signals)
        object.__setattr__(self, "units", {name: units.get(name, "") for name in signals})
        object.__setattr__(self, "descriptions", descriptions)
        object.__setattr__(self, "mode_switches", switches)
        object.__setattr__(self, "phases", phases)
        object.__setattr__(self, "metadata", dict(self.metadata or {}))

    # -- access ------------------------------------------------------------------------------

    def __getitem__(self, name: str) -> np.ndarray:
        """The signal ``name`` (read-only array); ``"time"`` gives the time vector.

        Raises
        ------
        UnknownSignalError
            If there is no such signal (the message names it and lists the known ones).
        """
        if name == TIME:
            return self.time
        try:
            return self.signals[name]
        except KeyError:
            raise UnknownSignalError(name, self.signals) from None

    def __contains__(self, name: object) -> bool:
        return name == TIME or name in self.signals

    def __len__(self) -> int:
        """Number of samples."""
        return int(self.time.shape[0])

    def __repr__(self) -> str:
        span = f"{self.time[0]:g}..{self.time[-1]:g} s" if len(self) else "empty"
        return (
            f"Results({len(self)} samples, {span}, {len(self.signals)} signals, "
            f"{len(self.mode_switches)} mode switches, phases={[p.name for p in self.phases]})"
        )

    @property
    def names(self) -> tuple[str, ...]:
        """Signal names in their stored order (``"time"`` excluded)."""
        return tuple(self.signals)

    def unit(self, name: str) -> str:
        """Unit of signal ``name`` (``"s"`` for ``"time"``)."""
        if name == TIME:
            return "s"
        self[name]
        return self.units[name]

    def phase(self, name: str) -> Phase | None:
        """The first phase called ``name``, or None."""
        return next((p for p in self.phases if p.name == name), None)

    def equals(self, other: Results, *, rtol: float = 0.0, atol: float = 0.0) -> bool:
        """Same signals (names, order, dtype kind, values within tolerance; NaN equals NaN), units,
        descriptions, events and metadata."""
        if not isinstance(other, Results) or self.names != other.names or len(self) != len(other):
            return False
        if not np.allclose(self.time, other.time, rtol=rtol, atol=atol):
            return False
        for name in self.names:
            a, b = self.signals[name], other.signals[name]
            if a.dtype.kind != b.dtype.kind or not np.allclose(a, b, rtol=rtol, atol=atol, equal_nan=True):
                return False
        return (
            self.units == other.units
            and self.descriptions == other.descriptions
            and self.mode_switches == other.mode_switches
            and self.phases == other.phases
            and self.metadata == other.metadata
        )

    def _replace(self, time: np.ndarray, signals: dict[str, np.ndarray], **changes: Any) -> Results:
        kwargs: dict[str, Any] = {
            "units": self.units,
            "descriptions": self.descriptions,
            "mode_switches": self.mode_switches,
            "phases": self.phases,
            "metadata": self.metadata,
        }
        kwargs.update(changes)
        return Results(time, signals, **kwargs)

    # -- transforms --------------------------------------------------------------------------

    def slice(self, t0: float | None = None, t1: float | None = None) -> Results:
        """The samples with ``t0 <= time <= t1`` (None: open end).

        Mode switches outside ``[t0, t1]`` are dropped; phases are clipped to ``[t0, t1]`` and
        dropped if they do not overlap it.  Metadata is kept.
        """
        lo = -math.inf if t0 is None else float(t0)
        hi = math.inf if t1 is None else float(t1)
        if hi < lo:
            raise ResultsError(f"slice end {hi} is before its start {lo}")
        mask = (self.time >= lo) & (self.time <= hi)
        phases = tuple(
            Phase(p.name, max(p.start, lo), min(p.end, hi)) for p in self.phases if p.end >= lo and p.start <= hi
        )
        switches = tuple(s for s in self.mode_switches if lo <= s.time <= hi)
        return self._replace(
            self.time[mask],
            {k: v[mask] for k, v in self.signals.items()},
            phases=phases,
            mode_switches=switches,
        )

    def resample(self, dt: float, *, t0: float | None = None, t1: float | None = None) -> Results:
        """The results on the uniform grid ``t0, t0 + dt, ...`` up to ``t1`` (default: the record's span).

        Float signals are interpolated linearly; integer and boolean signals (modes, flags) are
        held from the last sample at or before each grid point (zero-order hold, right-continuous
        at repeated event instants), with the first sample used before the record starts.
        Float interpolation is right-continuous at events too (see :func:`interpolate`); outside
        the record, float signals hold their end values.

        Raises
        ------
        ResultsError
            If ``dt <= 0`` or the results are empty.
        """
        dt = float(dt)
        if not dt > 0 or not math.isfinite(dt):
            raise ResultsError(f"resample step must be positive and finite, got {dt}")
        if len(self) == 0:
            raise ResultsError("cannot resample empty results")
        start = self.time[0] if t0 is None else float(t0)
        stop = self.time[-1] if t1 is None else float(t1)
        n = math.floor((stop - start) / dt * (1 + 1e-12) + 1e-9) + 1 if stop >= start else 0
        grid = start + dt * np.arange(n)
        idx = np.clip(np.searchsorted(self.time, grid, side="right") - 1, 0, len(self) - 1)
        signals = {}
        for name, v in self.signals.items():
            if v.dtype.kind == "f":
                signals[name] = interpolate(self.time, v, grid)
            else:
                signals[name] = v[idx]
        return self._replace(grid, signals)

    # -- pandas ------------------------------------------------------------------------------

    def to_pandas(self) -> Any:
        """A ``pandas.DataFrame`` indexed by ``time`` [s], one column per signal.

        ``df.attrs`` carries ``"units"`` (signal -> unit, plus ``"time": "s"``), ``"descriptions"``,
        ``"metadata"``, ``"mode_switches"`` and ``"phases"`` (lists of dicts).
        """
        import pandas as pd

        df = pd.DataFrame({k: np.array(v) for k, v in self.signals.items()}, index=pd.Index(self.time, name=TIME))
        df.attrs["units"] = {TIME: "s", **self.units}
        df.attrs["descriptions"] = dict(self.descriptions)
        df.attrs["metadata"] = dict(self.metadata)
        df.attrs["mode_switches"] = [s.as_dict() for s in self.mode_switches]
        df.attrs["phases"] = [p.as_dict() for p in self.phases]
        return df

    @classmethod
    def from_pandas(cls, df: Any) -> Results:
        """Inverse of :meth:`to_pandas`: the index is the time, ``df.attrs`` supplies the rest."""
        attrs = getattr(df, "attrs", {}) or {}
        units = {k: v for k, v in dict(attrs.get("units", {})).items() if k != TIME}
        return cls(
            np.asarray(df.index, dtype=float),
            {str(c): df[c].to_numpy() for c in df.columns},
            units=units,
            descriptions=dict(attrs.get("descriptions", {})),
            mode_switches=[ModeSwitch(**s) for s in attrs.get("mode_switches", [])],
            phases=[Phase(**p) for p in attrs.get("phases", [])],
            metadata=dict(attrs.get("metadata", {})),
        )

    # -- files -------------------------------------------------------------------------------

    def _header_document(self) -> dict[str, Any]:
        return {
            "descriptions": dict(self.descriptions),
            "dtypes": {k: v.dtype.str for k, v in self.signals.items()},
            "metadata": _jsonable(self.metadata, "metadata"),
            "mode_switches": [s.as_dict() for s in self.mode_switches],
            "phases": [p.as_dict() for p in self.phases],
        }

    @staticmethod
    def _from_document(time: np.ndarray, signals: dict[str, np.ndarray], units: dict, doc: dict) -> Results:
        return Results(
            time,
            signals,
            units=units,
            descriptions=doc.get("descriptions", {}),
            mode_switches=[ModeSwitch(**s) for s in doc.get("mode_switches", [])],
            phases=[Phase(**p) for p in doc.get("phases", [])],
            metadata=doc.get("metadata", {}),
        )

    def to_csv(self, path: str | PathLike[str]) -> Path:
        """Write the CSV format described in the module docstring (exact round trip); return the path.

        Raises
        ------
        ResultsFormatError
            If the metadata is not JSON-like.
        """
        path = Path(path)
        doc = json.dumps(self._header_document(), allow_nan=True, sort_keys=True)
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        writer.writerow([TIME, *self.names])
        writer.writerow(["s", *(self.units[k] for k in self.names)])
        columns = [_format_column(self.time), *(_format_column(v) for v in self.signals.values())]
        with path.open("w", encoding="utf-8", newline="") as f:
            f.write(f"{_CSV_TAG}\n# {doc}\n")
            f.write(buf.getvalue())
            f.writelines(",".join(row) + "\n" for row in zip(*columns, strict=True))
        return path

    @classmethod
    def from_csv(cls, path: str | PathLike[str]) -> Results:
        """Read a file written by :meth:`to_csv`.

        A file without the JSON comment line (two header rows only) is accepted too: its signals
        are read as float64 and it has no events or metadata.

        Raises
        ------
        ResultsFormatError
            If the header rows are missing or malformed, or the first column is not ``time``.
        """
        path = Path(path)
        with path.open(encoding="utf-8", newline="") as f:
            text = f.read()
        lines = text.splitlines()
        doc: dict[str, Any] = {}
        i = 0
        while i < len(lines) and lines[i].startswith("#"):
            body = lines[i][1:].strip()
            if body.startswith("{"):
                try:
                    doc = json.loads(body)
                except json.JSONDecodeError as exc:
                    raise ResultsFormatError(f"{path}: bad JSON header on line {i + 1}: {exc}") from None
            i += 1
        if len(lines) < i + 2:
            raise ResultsFormatError(f"{path}: expected a name row and a unit row after the comment lines")
        names, units = list(csv.reader(lines[i : i + 2]))
        if len(units) != len(names) or not names or names[0] != TIME:
            raise ResultsFormatError(f"{path}: first header row must start with {TIME!r} and match the unit row")
        data_lines = [ln for ln in lines[i + 2 :] if ln.strip()]
        if data_lines:
            try:
                data = np.loadtxt(data_lines, delimiter=",", dtype=float, ndmin=2)
            except ValueError as exc:
                raise ResultsFormatError(f"{path}: bad data row: {exc}") from None
            if data.shape[1] != len(names):
                raise SignalLengthError(f"{path}: rows have {data.shape[1]} columns, header has {len(names)}")
        else:
            data = np.empty((0, len(names)))
        dtypes = doc.get("dtypes", {})
        signals = {}
        for j, name in enumerate(names[1:], start=1):
            dtype = np.dtype(dtypes.get(name, "<f8"))
            col = data[:, j]
            signals[name] = col.astype(dtype) if dtype.kind != "b" else col != 0
        return cls._from_document(data[:, 0], signals, dict(zip(names[1:], units[1:], strict=True)), doc)

    def to_parquet(self, path: str | PathLike[str]) -> Path:
        """Write a Parquet file (needs ``pyarrow``); units go into field and schema metadata.

        Raises
        ------
        ResultsFormatError
            If the metadata is not JSON-like.
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        doc = self._header_document()
        doc["units"] = {TIME: "s", **self.units}
        fields = [pa.field(TIME, pa.float64(), metadata={"unit": "s"})]
        arrays = [pa.array(self.time)]
        for name, values in self.signals.items():
            arr = pa.array(values)
            fields.append(pa.field(name, arr.type, metadata={"unit": self.units[name]}))
            arrays.append(arr)
        schema = pa.schema(fields, metadata={_PARQUET_KEY: json.dumps(doc, allow_nan=True, sort_keys=True)})
        pq.write_table(pa.Table.from_arrays(arrays, schema=schema), path)
        return path

    @classmethod
    def from_parquet(cls, path: str | PathLike[str]) -> Results:
        """Read a file written by :meth:`to_parquet` (or any Parquet file with a float ``time`` column).

        Units come from the schema metadata, else from each field's ``unit`` metadata, else ``""``.
        """
        import pyarrow.parquet as pq

        table = pq.read_table(Path(path))
        meta = table.schema.metadata or {}
        doc = json.loads(meta[_PARQUET_KEY]) if _PARQUET_KEY in meta else {}
        if TIME not in table.column_names:
            raise ResultsFormatError(f"{path}: no {TIME!r} column")
        units = dict(doc.get("units", {}))
        signals = {}
        for fld in table.schema:
            if fld.name == TIME:
                continue
            signals[fld.name] = table.column(fld.name).to_numpy()
            if fld.name not in units and fld.metadata and b"unit" in fld.metadata:
                units[fld.name] = fld.metadata[b"unit"].decode()
        units.pop(TIME, None)
        time = table.column(TIME).to_numpy().astype(float)
        return cls._from_document(time, signals, units, doc)


# ---------------------------------------------------------------------------------------------
# builder
# ---------------------------------------------------------------------------------------------


class ResultsBuilder:
    """Collects samples row by row for a :class:`Results`, in amortised O(1) per row.

    Rows go into a preallocated ``(capacity, 1 + n_signals)`` float64 array that doubles when full.

    Parameters
    ----------
    names : sequence of str
        The signals, in the fixed order used by :meth:`append_row`.
    units, descriptions : mapping, optional
        As for :class:`Results`.
    dtypes : mapping of str to dtype, optional
        Signals to cast at :meth:`build` (e.g. ``{"gear": int, "Cl1_locked": bool}``); the others
        stay float64.  Values are stored as float64 while collecting, so integers beyond 2**53
        are not exact.
    capacity : int
        Initial number of rows.
    metadata : mapping, optional

    Examples
    --------
    >>> b = ResultsBuilder(["a_vehicle", "tau_out"], units={"a_vehicle": "m/s^2", "tau_out": "N*m"})
    >>> b.append(0.0, a_vehicle=0.1, tau_out=300.0)
    >>> b.append_row(0.001, [0.11, 301.0])
    >>> b.enter_phase("TORQUE", 0.001)
    >>> res = b.build()
    """

    def __init__(
        self,
        names: Sequence[str],
        *,
        units: Mapping[str, str] | None = None,
        descriptions: Mapping[str, str] | None = None,
        dtypes: Mapping[str, Any] | None = None,
        capacity: int = 1024,
        metadata: Mapping[str, Any] | None = None,
    ) -> None:
        names = tuple(names)
        for name in names:
            _check_name(name)
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise ResultsError(f"signal {dup!r} is declared twice")
        self._names = names
        self._index = {n: j for j, n in enumerate(names)}
        for mapping in (units or {}, descriptions or {}, dtypes or {}):
            for key in mapping:
                if key not in self._index and key != TIME:
                    raise UnknownSignalError(key, names)
        self.units = dict(units or {})
        self.descriptions = dict(descriptions or {})
        self._dtypes = {k: np.dtype(v) for k, v in (dtypes or {}).items()}
        self._data = np.empty((max(int(capacity), 1), 1 + len(names)))
        self._n = 0
        self._last_t = -math.inf
        self.mode_switches: list[ModeSwitch] = []
        self.phases: list[Phase] = []
        self._open_phase: tuple[str, float] | None = None
        self.metadata: dict[str, Any] = dict(metadata or {})

    @property
    def names(self) -> tuple[str, ...]:
        """Signal names in row order."""
        return self._names

    def __len__(self) -> int:
        return self._n

    def _check_time(self, t: float) -> float:
        t = float(t)
        if not math.isfinite(t):
            raise InvalidTimeError(f"sample time must be finite, got {t}")
        if t < self._last_t:
            raise InvalidTimeError(f"sample time {t!r} is before the previous sample {self._last_t!r}")
        return t

    def _reserve(self, rows: int) -> None:
        need = self._n + rows
        if need > self._data.shape[0]:
            new = np.empty((max(need, 2 * self._data.shape[0]), self._data.shape[1]))
            new[: self._n] = self._data[: self._n]
            self._data = new

    def append(self, t: float, **values: float) -> None:
        """Append one sample; every declared signal must be given by name.

        Raises
        ------
        UnknownSignalError, MissingSignalError, InvalidTimeError
        """
        if len(values) != len(self._names) or any(k not in self._index for k in values):
            unknown = [k for k in values if k not in self._index]
            if unknown:
                raise UnknownSignalError(unknown[0], self._names)
            raise MissingSignalError([n for n in self._names if n not in values])
        t = self._check_time(t)
        self._reserve(1)
        row = self._data[self._n]
        row[0] = t
        index = self._index
        for k, v in values.items():
            row[1 + index[k]] = v
        self._n += 1
        self._last_t = t

    def append_row(self, t: float, row: Sequence[float] | np.ndarray) -> None:
        """Append one sample given as a 1-D array in :attr:`names` order.

        Raises
        ------
        SignalLengthError, InvalidTimeError
        """
        arr = np.asarray(row, dtype=float)
        if arr.shape != (len(self._names),):
            raise SignalLengthError(f"row has shape {arr.shape}, expected ({len(self._names)},) for {self._names}")
        t = self._check_time(t)
        self._reserve(1)
        self._data[self._n, 0] = t
        self._data[self._n, 1:] = arr
        self._n += 1
        self._last_t = t

    def append_block(self, t: Sequence[float] | np.ndarray, rows: np.ndarray) -> None:
        """Append many samples at once: ``t`` shape ``(m,)``, ``rows`` shape ``(m, n_signals)``
        (e.g. the dense output of one integration step)."""
        tt = np.asarray(t, dtype=float).reshape(-1)
        arr = np.asarray(rows, dtype=float)
        if arr.shape != (tt.shape[0], len(self._names)):
            raise SignalLengthError(f"block has shape {arr.shape}, expected ({tt.shape[0]}, {len(self._names)})")
        if tt.size == 0:
            return
        if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) < 0):
            raise InvalidTimeError("block times must be finite and non-decreasing")
        self._check_time(tt[0])
        self._reserve(tt.shape[0])
        self._data[self._n : self._n + tt.shape[0], 0] = tt
        self._data[self._n : self._n + tt.shape[0], 1:] = arr
        self._n += tt.shape[0]
        self._last_t = float(tt[-1])

    def add_mode_switch(self, time: float, element: str, old: str, new: str, reason: str = "") -> None:
        """Record a :class:`ModeSwitch`."""
        self.mode_switches.append(ModeSwitch(time, element, old, new, reason))

    def add_phase(self, name: str, start: float, end: float) -> None:
        """Record a complete :class:`Phase`."""
        self.phases.append(Phase(name, start, end))

    def enter_phase(self, name: str | None, t: float) -> None:
        """Close the open phase (if any) at ``t`` and open ``name`` at ``t`` (None: open none)."""
        if self._open_phase is not None:
            prev, start = self._open_phase
            self.phases.append(Phase(prev, start, t))
        self._open_phase = None if name is None else (name, float(t))

    def build(self) -> Results:
        """The collected :class:`Results` (an open phase is closed at the last sample time).

        The builder may be used further; later rows do not change the returned results.
        """
        phases = list(self.phases)
        if self._open_phase is not None:
            name, start = self._open_phase
            end = self._last_t if self._n else start
            phases.append(Phase(name, start, max(start, end)))
        data = self._data[: self._n]
        signals = {}
        for j, name in enumerate(self._names, start=1):
            col = data[:, j].copy()
            dtype = self._dtypes.get(name)
            if dtype is not None:
                col = (col != 0) if dtype.kind == "b" else col.astype(dtype)
            signals[name] = col
        return Results(
            data[:, 0].copy(),
            signals,
            units=self.units,
            descriptions=self.descriptions,
            mode_switches=self.mode_switches,
            phases=phases,
            metadata=self.metadata,
        )
