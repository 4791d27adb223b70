"""Operating-point profiles: a table of time, speed, torque (and optionally oil temperature), or a
run-up / coast-down shortcut, and the source that hands each block its part of it.

A profile is piecewise linear between its points and holds its first and last values outside
them. A block takes the profile's *mean* speed, torque and oil temperature over its span (so the
shaft angle, the integral of the speed, is exact at every block boundary) and its mean
acceleration (the drive's; the mesh carries the gear's share of it, see docs/operating-points.md).

Files: CSV with a header row, or YAML (a list of mappings, or ``{points: [...]}``); the columns
``time_s``, ``speed_rad_per_s`` or ``speed_rpm``, ``torque_n_m`` and optionally
``oil_temperature_c``; ``#`` starts a comment. Every error names the file, the line and the value.
"""

from __future__ import annotations

import bisect
import csv
import dataclasses
import functools
import io
import math
from pathlib import Path

import numpy as np
import yaml

from ..core import GearSystem, OperatingCondition
from ..core.units import rad_per_s_from_rpm

__all__ = ["Profile", "ProfileError", "ProfileSource"]

_SPEEDS = {"speed_rad_per_s": 1.0, "speed_rpm": rad_per_s_from_rpm(1.0)}
_COLUMNS = ("time_s", *_SPEEDS, "torque_n_m", "oil_temperature_c")


class ProfileError(ValueError):
    """A profile that cannot be run: names the file (or shortcut), the line and the value."""


@dataclasses.dataclass(frozen=True, eq=False)
class Profile:
    """Points of a piecewise-linear operating trajectory: ``time`` [s] strictly increasing,
    ``speed`` [rad/s] (pinion), ``torque`` [N m] (load torque at the pinion), ``oil_temp_c``
    [degC] or None (the operating point's). ``source`` names it in errors and metadata; ``lines``
    gives each point's line in its file."""

    time: np.ndarray
    speed: np.ndarray
    torque: np.ndarray
    oil_temp_c: np.ndarray | None = None
    source: str = "profile"
    lines: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        n = self.time.size
        if n < 1:
            raise ProfileError(f"{self.source}: the profile has no points")
        columns = {"time": "time_s", "speed": "speed", "torque": "torque_n_m",
                   "oil_temp_c": "oil_temperature_c"}
        for name, column in columns.items():
            values = getattr(self, name)
            for i, v in enumerate([] if values is None else values.tolist()):
                if not math.isfinite(v):
                    raise ProfileError(f"{self._at(i)}: {column} = {v!r} is not a finite number")
        t, w, torque = self.time.tolist(), self.speed.tolist(), self.torque.tolist()
        for i in range(n):
            if t[i] < 0:
                raise ProfileError(f"{self._at(i)}: time_s = {t[i]!r} is negative; allowed: >= 0")
            if i and not t[i] > t[i - 1]:
                raise ProfileError(f"{self._at(i)}: time_s = {t[i]!r} does not increase (the point before is "
                                   f"at {t[i - 1]!r} s); allowed: strictly increasing times")  # fmt: skip
            if w[i] <= 0:
                raise ProfileError(f"{self._at(i)}: speed = {w[i]:.6g} rad/s ({w[i] * 30 / math.pi:.6g} "
                                   "rpm); allowed: > 0 (and at least the model's minimum speed)")  # fmt: skip
            if torque[i] < 0:
                raise ProfileError(f"{self._at(i)}: torque_n_m = {torque[i]!r}; allowed: >= 0")
            if self.oil_temp_c is not None and not -40.0 <= float(self.oil_temp_c[i]) <= 250.0:
                raise ProfileError(f"{self._at(i)}: oil_temperature_c = {float(self.oil_temp_c[i])!r}; "
                                   "allowed: -40 to 250")  # fmt: skip

    def _at(self, i: int) -> str:
        line = f" line {self.lines[i]}" if i < len(self.lines) else f" point {i}"
        return f"{self.source}{line}"

    # ---- construction -------------------------------------------------------------------------
    @classmethod
    def from_file(cls, path: str | Path) -> Profile:
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as err:
            raise ProfileError(f"cannot read profile {path}: {err.strerror}") from None
        header = None
        if path.suffix.lower() in (".yaml", ".yml"):
            rows, lines = _yaml_rows(text, str(path))
        elif path.suffix.lower() == ".csv":
            rows, lines, header = _csv_rows(text, str(path))
        else:
            raise ProfileError(f"profile {path}: the file must end in .csv, .yaml or .yml")
        return cls.from_rows(rows, source=str(path), lines=lines, header_line=header)

    @classmethod
    def from_rows(cls, rows: list[dict], *, source: str, lines: list[int] | None = None,
                  header_line: int | None = None) -> Profile:  # fmt: skip
        """From mappings with the profile's columns (values as numbers or numeric text); errors in
        the columns name ``header_line`` (a CSV's header), else the first point's line."""
        lines = list(lines or range(1, len(rows) + 1))
        if not rows:
            raise ProfileError(f"{source}: the profile has no points")
        columns = set(rows[0])
        unknown = columns - set(_COLUMNS)
        head = lines[0] if header_line is None else header_line
        if unknown:
            raise ProfileError(
                f"{source} line {head}: unknown column(s) {', '.join(sorted(unknown))}; "
                f"allowed: {', '.join(_COLUMNS)}"
            )
        speeds = [c for c in _SPEEDS if c in columns]
        missing = [c for c in ("time_s", "torque_n_m") if c not in columns]
        if len(speeds) != 1 or missing:
            raise ProfileError(
                f"{source} line {head}: needs the columns time_s, torque_n_m and one of "
                f"speed_rad_per_s, speed_rpm (has {', '.join(sorted(columns))})"
            )
        oil_col = ["oil_temperature_c"] if "oil_temperature_c" in columns else []
        cols = ["time_s", speeds[0], "torque_n_m", *oil_col]
        data = {c: np.empty(len(rows)) for c in cols}
        for i, row in enumerate(rows):
            if set(row) != columns:
                raise ProfileError(
                    f"{source} line {lines[i]}: columns {', '.join(sorted(row))} differ from the "
                    f"first point's ({', '.join(sorted(columns))})"
                )
            for c in cols:
                try:
                    data[c][i] = float(row[c])
                except (TypeError, ValueError):
                    raise ProfileError(
                        f"{source} line {lines[i]}: {c} = {row[c]!r} is not a number"
                    ) from None
        oil = data.get("oil_temperature_c")
        return cls(
            time=data["time_s"],
            speed=data[speeds[0]] * _SPEEDS[speeds[0]],
            torque=data["torque_n_m"],
            oil_temp_c=oil,
            source=source,
            lines=tuple(lines),
        )

    @classmethod
    def ramp(
        cls,
        speed0: float,
        speed1: float,
        seconds: float,
        torque: float,
        *,
        start: float = 0.0,
        kind: str = "run-up",
    ) -> Profile:
        """A linear speed ramp from ``speed0`` to ``speed1`` [rad/s] over ``seconds`` from ``start``,
        at a constant torque (a run-up or a coast-down)."""
        rpm = 30 / math.pi
        source = f"{kind} {speed0 * rpm:.6g} to {speed1 * rpm:.6g} rpm in {seconds:.6g} s"
        if not (math.isfinite(seconds) and seconds > 0):
            raise ProfileError(f"{source}: the duration {seconds!r} s must be positive")
        if not (math.isfinite(start) and start >= 0):
            raise ProfileError(f"{source}: the start {start!r} s must be >= 0")
        t = np.array([start, start + seconds])
        return cls(time=t, speed=np.array([speed0, speed1]), torque=np.array([torque, torque]), source=source)

    # ---- evaluation ---------------------------------------------------------------------------
    @property
    def end(self) -> float:
        """Time of the last point [s]."""
        return float(self.time[-1])

    def at(self, t: float) -> tuple[float, float]:
        """(speed, torque) at time t."""
        return float(np.interp(t, self.time, self.speed)), float(np.interp(t, self.time, self.torque))

    def mean(self, values: np.ndarray, t0: float, t1: float) -> float:
        """Exact mean of the piecewise-linear ``values`` over [t0, t1]."""
        inside = self.time[(self.time > t0) & (self.time < t1)]
        knots = np.concatenate([[t0], inside, [t1]])
        v = np.interp(knots, self.time, values)
        return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(knots)) / (t1 - t0))

    def block(self, base: OperatingCondition, t0: float, t1: float) -> OperatingCondition:
        """The operating point of a block spanning [t0, t1]: ``base`` with the profile's mean speed,
        torque (and oil temperature) and mean acceleration there."""
        i = bisect.bisect_right(self._times, t0) - 1
        if 0 <= i < len(self._times) - 1 and t1 <= self._times[i + 1]:
            # within one linear segment (a block of a run-up, mostly): each mean is the mean of the
            # values at the ends, the trapezoid of ``mean`` (a tenth of its cost: once a block)
            ta, tb = self._times[i], self._times[i + 1]
            f0, f1 = (t0 - ta) / (tb - ta), (t1 - ta) / (tb - ta)

            def ends(v: list[float]) -> tuple[float, float]:
                return v[i] + (v[i + 1] - v[i]) * f0, v[i] + (v[i + 1] - v[i]) * f1

            (speed0, speed1), torque = ends(self._values[0]), ends(self._values[1])
            fields = {"speed": 0.5 * (speed0 + speed1), "torque": 0.5 * (torque[0] + torque[1])}
            if self.oil_temp_c is not None:
                fields["oil_temp_c"] = 0.5 * sum(ends(self._values[2]))
        else:
            speed0, _ = self.at(t0)
            speed1, _ = self.at(t1)
            fields = {"speed": self.mean(self.speed, t0, t1), "torque": self.mean(self.torque, t0, t1)}
            if self.oil_temp_c is not None:
                fields["oil_temp_c"] = self.mean(self.oil_temp_c, t0, t1)
        return dataclasses.replace(base, **fields, acceleration=(speed1 - speed0) / (t1 - t0))

    @functools.cached_property
    def _times(self) -> list[float]:
        return self.time.tolist()

    @functools.cached_property
    def _values(self) -> tuple[list[float], ...]:
        """(speed, torque[, oil temperature]) as lists (``block``'s)."""
        columns = (self.speed, self.torque) + (() if self.oil_temp_c is None else (self.oil_temp_c,))
        return tuple(c.tolist() for c in columns)

    def check(self, system: GearSystem, base: OperatingCondition) -> None:
        """ProfileError naming the point if the model cannot run it: a speed below its minimum,
        or a deceleration the load torque cannot hold (the mesh would have to pull)."""
        for i, w in enumerate(self.speed):
            try:
                system.check_speed(dataclasses.replace(base, speed=float(w)))
            except ValueError as err:
                raise ProfileError(f"{self._at(i)}: {err}; a run from standstill starts there") from None
        for i in range(1, self.time.size):
            alpha = (self.speed[i] - self.speed[i - 1]) / (self.time[i] - self.time[i - 1])
            for j in (i - 1, i):
                op = dataclasses.replace(
                    base, speed=float(self.speed[j]), torque=float(self.torque[j]), acceleration=float(alpha)
                )
                try:
                    system.mesh_torque(op)
                except ValueError as err:
                    raise ProfileError(f"{self._at(j)}: {err}") from None

    def as_dict(self) -> dict:
        out = {
            "source": self.source,
            "time_s": self.time.tolist(),
            "speed_rad_per_s": self.speed.tolist(),
            "torque_n_m": self.torque.tolist(),
        }
        if self.oil_temp_c is not None:
            out["oil_temperature_c"] = self.oil_temp_c.tolist()
        return out


class ProfileSource:
    """Blocks follow ``profile`` from the start of the run; ``base`` gives what the profile does
    not (friction, gear errors, faults, the model)."""

    planned = True  # (``at`` depends on its arguments alone: the engine may ask it ahead)

    def __init__(self, profile: Profile, base: OperatingCondition, *, block_seconds: float) -> None:
        self.profile = profile
        self.base = base
        self.dt = block_seconds
        self.initial = profile.block(base, 0.0, block_seconds)

    def at(self, block: int, t: float, current: OperatingCondition) -> OperatingCondition:
        return self.profile.block(self.base, t, t + self.dt)


def _csv_rows(text: str, source: str) -> tuple[list[dict], list[int], int]:
    rows, lines, header, header_line = [], [], None, 0
    for number, line in enumerate(text.splitlines(), 1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        cells = [c.strip() for c in next(csv.reader(io.StringIO(body)))]
        if header is None:
            header, header_line = cells, number
            continue
        if len(cells) != len(header):
            raise ProfileError(
                f"{source} line {number}: {len(cells)} values for the {len(header)} columns "
                f"{', '.join(header)}"
            )
        rows.append(dict(zip(header, cells, strict=True)))
        lines.append(number)
    if header is None:
        raise ProfileError(f"{source}: empty (a header row and at least one point are needed)")
    return rows, lines, header_line


def _yaml_rows(text: str, source: str) -> tuple[list[dict], list[int]]:
    try:
        node = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ProfileError(f"{source} is not valid YAML: {err}") from None
    if isinstance(data, dict) and set(data) == {"points"}:
        data = data["points"]
        node = next(v for k, v in node.value if k.value == "points")
    if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
        example = "- {time_s: 0, speed_rpm: 1000, torque_n_m: 56.5}"
        raise ProfileError(f"{source}: give a list of points, e.g. {example}")
    return data, [item.start_mark.line + 1 for item in node.value]
