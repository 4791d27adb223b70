"""Tooth faults through the hunting-tooth cycle: which pair slot holds a faulty tooth in each
mesh cycle, and how big the fault is by then (numpy only).

A fault on tooth t of a gear with z teeth is in mesh once per revolution of that gear: the pair
it belongs to enters at cycles t, t + z, t + 2z, ... and stays in contact for the slots it passes
through. A cycle's *key* lists (slot, fault at its current size) for every slot holding a faulty
tooth; cycles with equal keys share one discretisation, and a cycle with no faulty tooth in mesh
has the key () (the healthy cycle).
"""

from __future__ import annotations

import math

import numpy as np

from .config import ToothFault

__all__ = ["FaultKey", "FaultSchedule", "describe_fault", "fault_record"]


class FaultKey(tuple):
    """A cycle's key ((slot, fault), ...) that keeps its hash: the stepper's and the speed families'
    tables are keyed by it (with an operating point) several times a block, and a tuple hashes its
    faults, pydantic models, again each time. Equal to, and hashed as, the plain tuple; pickled as
    one made again (the hash of its faults' strings differs from process to process)."""

    def __hash__(self) -> int:
        h = self.__dict__.get("_hash")
        if h is None:
            h = self.__dict__["_hash"] = tuple.__hash__(self)
        return h

    def __reduce__(self):
        return FaultKey, (tuple(self),)


def fault_record(fault: ToothFault) -> dict:
    """The ground-truth record of a tooth fault (the fields of geardyn_msgs/Fault and its details)."""
    rec = {"kind": fault.kind, "gear": fault.gear, "tooth": fault.tooth, "size": fault.size,
           "size_unit": "m" if fault.size_field else ""}  # fmt: skip
    if fault.kind == "root_crack":
        rec["crack_angle_rad"] = fault.crack_angle_rad
    if fault.kind in ("spall", "chipped"):
        rec["width_m"] = fault.width_m
    return rec


def describe_fault(rec: dict) -> str:
    """One line for a fault record: 'root_crack on the pinion tooth 3, 0.001 m'."""
    where = rec["gear"] + (f" tooth {rec['tooth']}" if rec.get("tooth", -1) >= 0 else "")
    if rec.get("component") == "bearing":
        size = f"{rec['size']:.4g} m wide, {rec['depth_m']:.4g} m deep"
        return f"{rec['kind']} in the {rec['gear']} bearing, {size}"
    size = f", {rec['size']:.4g} {rec['size_unit']}" if rec.get("size_unit") else ""
    return f"{rec['kind']} on the {where}{size}"


class FaultSchedule:
    """The tooth faults of a run, located cycle by cycle.

    ``system``: the GearSystem (its pair slots and tooth counts); ``since``: the mesh cycle from
    which the faults' load cycles (for growth) are counted.
    """

    def __init__(self, faults: tuple[ToothFault, ...], system, since: int = 0) -> None:
        self.faults = tuple(faults)
        self.system = system
        self.z_p, self.z_g, self.since = system.geometry.z_p, system.geometry.z_g, since
        self._growing = any(f.growth_m_per_load_cycle > 0 for f in self.faults)
        self._period_keys: list[tuple] | None = None  # without growth, the keys of cycles 0 ... period-1

    def __bool__(self) -> bool:
        return bool(self.faults)

    @property
    def growing(self) -> bool:
        """Whether a fault grows with its load cycles (its cycles' keys then never repeat)."""
        return self._growing

    def _teeth(self, gear: str) -> int:
        return self.z_p if gear == "pinion" else self.z_g

    @property
    def period(self) -> int:
        """Mesh cycles after which the faulty cycles repeat (growth aside)."""
        gears = {f.gear for f in self.faults}
        if not gears:
            return 1
        if gears == {"pinion", "gear"}:
            return self.z_p * self.z_g // math.gcd(self.z_p, self.z_g)
        return self._teeth(gears.pop())

    def sized(self, cycle: int) -> tuple[ToothFault, ...]:
        """The faults at their size in mesh cycle ``cycle``."""
        if not self._growing:
            return self.faults
        out = []
        for f in self.faults:
            z = self._teeth(f.gear)
            # revolutions completed since the faults were set, counted when the tooth enters mesh
            first = self.since + (f.tooth - self.since) % z
            out.append(f.at_load_cycles(max((cycle - first) // z, 0)))
        return tuple(out)

    def keys(self, cycles: np.ndarray) -> list[tuple]:
        """One key per mesh cycle: ((slot, fault), ...) of the slots that hold a faulty tooth. Without
        growth they repeat with ``period``: taken from one period's, the same key objects every time
        (the stepper asks for every block's cycles)."""
        if not self._growing:
            if self._period_keys is None:
                self._period_keys = self._keys(np.arange(self.period))
            table, period = self._period_keys, len(self._period_keys)
            return [table[c % period] for c in np.asarray(cycles, dtype=np.int64).tolist()]
        return self._keys(cycles)

    def _keys(self, cycles: np.ndarray) -> list[tuple]:
        cycles = np.asarray(cycles, dtype=np.int64)
        tp, tg = self.system.slot_teeth(cycles)
        hits = [(i, np.nonzero((tp if f.gear == "pinion" else tg) == f.tooth))
                for i, f in enumerate(self.faults)]  # fmt: skip
        keys: list[list] = [[] for _ in range(cycles.size)]
        for i, (rows, slots) in hits:
            for r, s in zip(rows.tolist(), slots.tolist(), strict=True):
                keys[r].append((s, i))
        out = []
        for c, k in zip(cycles.tolist(), keys, strict=True):
            if not k:
                out.append(())
                continue
            sized = self.sized(c)
            # by slot, then fault (not the faults themselves, which do not order): a pair may hold two
            out.append(FaultKey((s, sized[i]) for s, i in sorted(k)))
        return out
