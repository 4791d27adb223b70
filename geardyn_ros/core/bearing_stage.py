"""The rolling-element bearings' part of a block: the defects' forces on the shafts, the gear
pair's response to them added to the stepper's samples, and the defects' ground-truth records.
Between the stepper and the sensors, so probes, bearing forces and accelerometers all see it."""

from __future__ import annotations

import dataclasses

from .bearings import BearingDefects, characteristic_orders
from .block import Block
from .config import BearingFault, defect_limit
from .defect_response import DefectResponse
from .model import GearSystem, OperatingCondition

__all__ = ["BearingStage", "bearing_fault_record", "bearing_fault_records"]

_ORDER = {"outer_race": "bpfo", "inner_race": "bpfi", "rolling_element": "bsf"}


def bearing_fault_record(fault: BearingFault, bearing, width: float | None = None) -> dict:
    """The ground-truth record of a bearing defect (the fields of geardyn_msgs/Fault and details):
    kind ``<kind>_defect``, ``gear`` the shaft whose bearing it is, tooth -1, size its width."""
    order = _ORDER[fault.kind]
    return {"kind": f"{fault.kind}_defect", "gear": fault.bearing, "tooth": -1,
            "size": fault.width_m if width is None else width, "size_unit": "m", "component": "bearing",
            "depth_m": fault.depth_m, "position_rad": fault.position_rad,
            "characteristic": order, "order": characteristic_orders(bearing)[order]}  # fmt: skip


def bearing_fault_records(config) -> list[dict]:
    """Records of the configured bearing faults at their initial widths."""
    return [bearing_fault_record(f, getattr(config.bearings, f.bearing)) for f in config.bearings.faults]


class BearingStage:
    """The bearings of a run: their defects (settable while running) and the response to them."""

    def __init__(self, system: GearSystem, sample_rate: float, seed: int = 0) -> None:
        cfg = system.config
        self.system = system
        self.bearings = {n: b for n in ("pinion", "gear") if (b := getattr(cfg.bearings, n)) is not None}
        self.defects: BearingDefects | None = None
        if self.bearings:
            supports = {"pinion": cfg.pinion.support, "gear": cfg.gear.support}
            stiffness = {
                n: 0.5 * (supports[n].bearing_stiffness_x_n_per_m + supports[n].bearing_stiffness_y_n_per_m)
                for n in self.bearings
            }
            op = OperatingCondition.from_config(cfg)
            load = system.mesh_torque(op) / system.geometry.r_bp  # the static mesh load on each bearing
            self.defects = BearingDefects(self.bearings, stiffness, dict.fromkeys(self.bearings, load),
                                          cfg.bearings.faults, seed)  # fmt: skip
        self.response = DefectResponse(sample_rate)
        self._pending: tuple[BearingFault, ...] | None = None

    def set_faults(self, faults: tuple[BearingFault, ...] | None) -> None:
        """The defects in force from the next block on (None: as configured); any thread."""
        self._pending = self.system.config.bearings.faults if faults is None else tuple(faults)

    @property
    def idle(self) -> bool:
        """No defect in force or pending and no response ringing: ``process`` changes nothing."""
        d = self.defects
        return self._pending is None and (d is None or (not d.faults and self.response.quiet))

    def state(self) -> int | None:
        """The stage's state while ``idle``, to go back to with :meth:`restore`."""
        return None if self.defects is None else self.defects._count

    def restore(self, state: int | None) -> None:
        """Back to an ``idle`` :meth:`state`: a defect that came into force since is pending again
        (unless another is pending already), and its response is gone."""
        if self.defects is None:
            return
        if self.defects.faults:
            if self._pending is None:
                self._pending = self.defects.faults
            self.defects.set_faults((), {})
        self.defects._count = state
        self.response.reset()

    def reset(self) -> None:
        self.response.reset()

    def warm(self, block: Block) -> None:
        """Load the compiled kernels now, on a copy with a defect, not in the first real-time block."""
        if not self.bearings:
            return
        name, bearing = next(iter(self.bearings.items()))
        width = 0.5 * defect_limit(bearing, "outer_race")
        fault = BearingFault(kind="outer_race", bearing=name, width_m=width)
        stage = BearingStage(self.system, 1.0 / self.response.h)
        stage.set_faults((fault,))
        stage.process(block)

    def process(self, block: Block) -> Block:
        """``block`` with the defects' forces and the response to them, and their records."""
        if self.defects is None:
            return block
        angles = {"pinion": block["pinion_rotation_angle"], "gear": block["gear_rotation_angle"]}
        first = {n: float(a[0]) for n, a in angles.items()}
        if self._pending is not None:
            faults, self._pending = self._pending, None
            self.defects.set_faults(faults, first)
        if not self.defects.faults and self.response.quiet:
            return block
        rec = block.record
        load = rec.static_mesh_load if rec is not None else 0.0
        block = self.response.apply(block, self.defects.forces(angles, load))  # the response rings on
        if rec is None or not self.defects.faults:
            return block
        widths = self.defects.widths(first)
        records = tuple(bearing_fault_record(f, self.bearings[f.bearing], w)
                        for f, w in zip(self.defects.faults, widths, strict=True))  # fmt: skip
        return dataclasses.replace(block, record=dataclasses.replace(rec, faults=rec.faults + records))
