"""The per-block step every run shares: the node is "engine + pacing + ROS sink", an offline run
"engine + file sinks, as fast as possible" (architecture.md).

Each step takes the operating point for the block (a change enters between blocks, the state
carries over), notes it in the recording's operating-point history, advances the stepper by one
block and builds the block's messages (serialised once; the caller publishes and/or records the
bytes). So the node and `geardyn simulate --out` produce the same data by construction.
"""

from __future__ import annotations

from ..core import Block, GearSystem, OperatingCondition, Stepper
from .outputs import BlockOutputs, OutputSettings
from .recording import RunRecorder

__all__ = ["RunEngine"]


class RunEngine:
    """One run, block by block. ``recorder`` (optional) keeps the bag."""

    def __init__(self, system: GearSystem, op: OperatingCondition, *, sample_rate: float, block_samples: int,
                 outputs: OutputSettings, seed: int = 0, initial: str = "steady",
                 recorder: RunRecorder | None = None) -> None:  # fmt: skip
        self.stepper = Stepper(system, op, sample_rate=sample_rate, initial=initial)
        self.builder = BlockOutputs(system, outputs, seed=seed)
        self.op = op
        self.block_samples = block_samples
        self.t_block = block_samples / sample_rate
        self.recorder = recorder

    def step(self, k: int, op: OperatingCondition, *, stamp_ns: int, rtf: float) -> tuple[Block, list]:
        """Block ``k`` at ``op``: (the block, its ``(relative topic, CDR bytes)`` messages)."""
        if op != self.op:
            self.stepper.set_operating_point(op)
            self.op = op
        if self.recorder is not None:
            self.recorder.operating_point(k, k * self.t_block, op)
        block = self.stepper.advance(self.block_samples)
        return block, self.builder.messages(block, stamp_ns=stamp_ns, sequence=k, rtf=rtf)

    def record(self, messages: list[tuple[str, bytes]], log_ns: int) -> None:
        """Write messages to the bag (if recording), logged at ``log_ns``."""
        if self.recorder is not None:
            self.recorder.write([(rel, log_ns, data) for rel, data in messages])

    def with_sensors(self, block: Block) -> Block:
        """The block with the transducer channels of its messages (for other sinks)."""
        return self.builder.with_sensors(block)
