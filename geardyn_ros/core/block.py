"""A block of output samples and the typed record of what was in force: the one thing every
consumer (ROS, MCAP, Rerun, files, sweep features) takes."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .channels import unit_of

if TYPE_CHECKING:
    from .model import LTVModel, OperatingCondition

__all__ = ["Block", "BlockRecord", "concatenate", "unit_of"]


@dataclass(frozen=True)
class BlockRecord:
    """What was in force during a block (the stepper writes it; sinks only read it).

    ``op`` is the operating point in force during the block (a change enters at its first
    sample); friction, mesh frequency and eccentricities are the model's at ``op``.
    ``mesh_cycle`` and the teeth are those of the block's first sample: ``pinion_teeth`` /
    ``gear_teeth`` name the physical tooth (0 ... z-1) of every pair slot, ``pairs_in_contact``
    which slots carry load. ``faults`` are ground-truth fault records (the fields of
    geardyn_msgs/Fault plus ``details``) at their current sizes. ``natural_frequencies`` are
    those of the averaged model at ``op`` [Hz], computed when first read (from ``ltv_model``: no
    eigenproblem on the stepper's path). The contact fields say how much of the block the teeth
    spent separated or on their coast flanks, and how often a flank struck after free flight.
    """

    op: OperatingCondition
    friction_law: str
    mu_mean: float
    mesh_frequency: float  # [Hz]
    pinion_eccentricity_m: float
    gear_eccentricity_m: float
    faults: tuple[dict, ...] = ()
    mesh_cycle: int = -1  # -1: not known (a recorded block)
    pinion_teeth: tuple[int, ...] = ()
    gear_teeth: tuple[int, ...] = ()
    pairs_in_contact: tuple[bool, ...] = ()
    ltv_model: LTVModel | None = field(default=None, compare=False, repr=False)  # the model in force
    static_mesh_load: float = 0.0  # total static normal load of the mesh [N]
    mesh_torque: float = 0.0  # pinion-side torque the mesh carries: load + gear inertia x acceleration [N m]
    drive_torque: float = 0.0  # the drive's torque on the pinion shaft: mesh torque + J_p alpha [N m]
    contact: str = "linear"  # the contact model: nonlinear (unilateral, with backlash) or linear
    separation_fraction: float = 0.0  # of the block's samples with the teeth separated (free flight)
    back_contact_fraction: float = 0.0  # ... with the coast flanks in contact
    impacts: int = 0  # flanks closing after free flight during the block

    @property
    def natural_frequencies(self) -> tuple[float, ...]:
        """Undamped natural frequencies of the averaged model in force [Hz], ascending."""
        return self.ltv_model.natural_frequency_tuple if self.ltv_model is not None else ()

    @property
    def speed(self) -> float:
        """Pinion speed [rad/s]."""
        return self.op.speed

    @property
    def torque(self) -> float:
        """Pinion input torque [N m]."""
        return self.op.torque

    @property
    def oil_temp_c(self) -> float:
        return self.op.oil_temp_c

    @property
    def model(self) -> str:
        """``mdof`` or ``sdof``."""
        return self.op.kind

    def teeth_in_contact(self) -> list[tuple[int, int]]:
        """(pinion tooth, gear tooth) of every pair carrying load at the block's first sample."""
        return [(p, g) for p, g, on in zip(self.pinion_teeth, self.gear_teeth, self.pairs_in_contact,
                                           strict=False) if on]  # fmt: skip


@dataclass(frozen=True)
class Block:
    """Samples of named channels at a fixed rate; ``t0`` is the time of the first sample [s].

    Angles and speeds named ``pinion_angle``/``gear_angle``/``*_speed`` are the vibratory
    parts (rad, rad/s) about the nominal rotation; ``*_rotation_angle`` are the total shaft
    angles. Displacements and forces are in the model frame (x along the LOA from the pinion
    base circle towards the gear's, y towards the pinion centre). Every channel is named in
    ``core.channels``.
    """

    t0: float
    sample_rate: float
    channels: dict[str, np.ndarray]
    sequence: int = 0
    record: BlockRecord | None = field(default=None, compare=False)

    @property
    def n(self) -> int:
        return len(next(iter(self.channels.values()))) if self.channels else 0

    @property
    def times(self) -> np.ndarray:
        return self.t0 + np.arange(self.n) / self.sample_rate

    def __getitem__(self, name: str) -> np.ndarray:
        return self.channels[name]

    def units(self) -> dict[str, str]:
        return {k: unit_of(k) for k in self.channels}

    def tail(self, start: int) -> Block:
        """The samples from index ``start`` on."""
        return Block(t0=self.t0 + start / self.sample_rate, sample_rate=self.sample_rate,
                     channels={k: v[start:] for k, v in self.channels.items()}, sequence=self.sequence,
                     record=self.record)  # fmt: skip


def concatenate(blocks: list[Block]) -> Block:
    """Join consecutive blocks of one run into one (the record is the last block's)."""
    if not blocks:
        raise ValueError("no blocks to join")
    if len(blocks) == 1:
        return blocks[0]
    names = blocks[0].channels.keys()
    return Block(
        t0=blocks[0].t0,
        sample_rate=blocks[0].sample_rate,
        channels={k: np.concatenate([b.channels[k] for b in blocks]) for k in names},
        sequence=blocks[0].sequence,
        record=blocks[-1].record,
    )
