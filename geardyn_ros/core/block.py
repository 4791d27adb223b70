"""A block of output samples: the one thing every consumer (ROS, MCAP, Rerun, files) takes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CHANNEL_UNITS", "Block", "concatenate", "unit_of"]

CHANNEL_UNITS = {
    "dte": "m", "dte_velocity": "m/s",
    "pinion_x": "m", "pinion_y": "m", "gear_x": "m", "gear_y": "m",
    "pinion_x_velocity": "m/s", "pinion_y_velocity": "m/s",
    "gear_x_velocity": "m/s", "gear_y_velocity": "m/s",
    "pinion_bearing_fx": "N", "pinion_bearing_fy": "N", "gear_bearing_fx": "N", "gear_bearing_fy": "N",
    "mesh_normal_force": "N", "mesh_friction_force": "N", "mesh_stiffness": "N/m", "mu_in_force": "1",
    "pinion_angle": "rad", "gear_angle": "rad", "pinion_speed": "rad/s", "gear_speed": "rad/s",
    "pinion_rotation_angle": "rad", "gear_rotation_angle": "rad", "mesh_phase": "1",
    "pinion_x_probe": "V", "pinion_y_probe": "V", "gear_x_probe": "V", "gear_y_probe": "V",
    "housing_acceleration": "m/s^2", "mesh_cycle": "1", "ste": "m",
}  # fmt: skip


def unit_of(name: str) -> str:
    """SI unit of a channel (per-pair channels follow their kind)."""
    if name in CHANNEL_UNITS:
        return CHANNEL_UNITS[name]
    if name.endswith("_stiffness"):
        return "N/m"
    if name.endswith(("_normal_load", "_friction_force")):
        return "N"
    raise KeyError(f"no unit known for channel {name!r}")


@dataclass(frozen=True)
class Block:
    """Samples of named channels at a fixed rate; ``t0`` is the time of the first sample [s].

    Angles and speeds named ``pinion_angle``/``gear_angle``/``*_speed`` are the vibratory
    parts (rad, rad/s) about the nominal rotation; ``*_rotation_angle`` are the total shaft
    angles. Displacements and forces are in the model frame (x along the LOA from the pinion
    base circle towards the gear's, y towards the pinion centre).
    """

    t0: float
    sample_rate: float
    channels: dict[str, np.ndarray]
    sequence: int = 0
    info: dict = field(default_factory=dict)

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


def concatenate(blocks: list[Block]) -> Block:
    """Join consecutive blocks of one run into one."""
    if not blocks:
        raise ValueError("no blocks to join")
    names = blocks[0].channels.keys()
    return Block(
        t0=blocks[0].t0,
        sample_rate=blocks[0].sample_rate,
        channels={k: np.concatenate([b.channels[k] for b in blocks]) for k in names},
        sequence=blocks[0].sequence,
        info=dict(blocks[-1].info),
    )
