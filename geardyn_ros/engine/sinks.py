"""Sinks with no ROS in them: keep the blocks in memory (a whole run or its tail), or write every
channel to an .npz or .csv file."""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path

import numpy as np

from .. import __version__
from ..core import Block, concatenate
from ..core.channels import channel
from .engine import RunBlock, RunContext

__all__ = ["ArraysSink", "Collector"]


class Collector:
    """Keeps the blocks of a run (the last ``keep`` blocks if given) and their tachometer edges
    (so a long run with ``keep`` holds bounded memory)."""

    def __init__(self, keep: int | None = None) -> None:
        self.blocks: deque[Block] = deque(maxlen=keep)
        self._edges: deque[dict[str, np.ndarray]] = deque(maxlen=keep)
        self.context: RunContext | None = None

    def open(self, run: RunContext) -> None:
        self.context = run

    def write(self, block: RunBlock) -> None:
        self.blocks.append(block.block)
        self._edges.append(block.tach_edges)

    @property
    def edges(self) -> dict[str, list[np.ndarray]]:
        """Each shaft's edge times [s], block by block (those of the kept blocks)."""
        out: dict[str, list[np.ndarray]] = {}
        for edges in self._edges:
            for shaft, t in edges.items():
                out.setdefault(shaft, []).append(t)
        return out

    def close(self) -> None:
        pass

    def result(self) -> Block:
        """The kept blocks as one."""
        return concatenate(list(self.blocks))

    def tach_edges(self) -> dict[str, np.ndarray]:
        """Each shaft's edge times [s] over the kept blocks."""
        return {shaft: np.concatenate(ts) if ts else np.zeros(0) for shaft, ts in self.edges.items()}


class ArraysSink(Collector):
    """Every channel of the run (physics, sensors, bookkeeping) to ``path``: ``.npz`` (arrays named
    by channel, ``time``, the tachometers' ``<shaft>_tach_edges`` [s] and a JSON ``metadata``:
    units, configuration, settings, operating point) or ``.csv`` (a ``time_s`` column and one
    column per channel, the unit in its name)."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = Path(path)
        if self.path.suffix.lower() not in (".npz", ".csv"):
            raise ValueError(f"--out {self.path}: the file must end in .mcap, .npz or .csv")

    def close(self) -> None:
        block = self.result()
        run = self.context
        rec = block.record
        meta = {
            "software": f"geardyn_ros {__version__}", "config": run.system.config.name,
            "speed_rad_per_s": rec.speed, "torque_n_m": rec.torque, "oil_temp_c": rec.oil_temp_c,
            "model": rec.model, "friction_law": rec.friction_law, "mu_mean": rec.mu_mean,
            "t0_s": block.t0, "sample_rate_hz": block.sample_rate, "units": block.units(),
            "descriptions": {k: channel(k).description for k in block.channels},
            "settings": run.settings.model_dump(), "operating_point": run.initial.as_dict(),
            "configuration": run.system.config.model_dump(mode="json"),
        }  # fmt: skip
        if self.path.suffix.lower() == ".npz":
            edges = {f"{shaft}_tach_edges": t for shaft, t in self.tach_edges().items()}
            np.savez_compressed(
                self.path, time=block.times, metadata=json.dumps(meta), **block.channels, **edges
            )
        else:
            names = list(block.channels)
            units = block.units()
            header = ",".join(["time_s"] + [f"{n}_{units[n]}".replace("/", "_per_") for n in names])
            data = np.column_stack([block.times] + [block.channels[n] for n in names])
            np.savetxt(self.path, data, delimiter=",", header=header, comments="", fmt="%.10g")
