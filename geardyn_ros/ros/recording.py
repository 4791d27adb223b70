"""Recording a run (the node's or an offline one) into a bag that says how it was made.

Every file of the bag starts with a ``geardyn`` metadata record: software version, where the
run came from, the full model configuration (JSON, SI), the run settings, the initial
operating point and the seed. The operating-point history (every change, with its block
and time) is written at the end as ``geardyn.operating_points``; the per-block
``state`` topic carries the same history in the data itself, so it survives a crash.
"""

from __future__ import annotations

import datetime
import json

from .. import __version__
from ..bag import BagWriter, ProcessBagWriter, QosSpec
from ..core import GearSystem, OperatingCondition
from ..core.bearing_stage import bearing_fault_records
from ..core.model import gear_faults
from ..engine import ContactTally, RunBlock, RunContext, RunStatus
from .outputs import CLOCK_TOPIC, DIAGNOSTICS_TOPIC, RosEncoder, block_topics

__all__ = ["MAX_HISTORY", "BagSink", "run_metadata"]

MAX_HISTORY = 10_000  # operating-point changes kept in the metadata (the state topic has all)


def run_metadata(
    *,
    source: str,
    system: GearSystem,
    settings: dict,
    op: OperatingCondition,
    seed: int,
    command: str,
    created: str | None = None,
) -> dict[str, dict[str, str]]:
    """The ``geardyn`` metadata record of a bag. ``created``: default the current UTC time
    (a sweep passes a fixed text, so its bags are byte for byte the same on every run)."""
    return {
        "geardyn": {
            "software": f"geardyn_ros {__version__}",
            "source": source,
            "created": created or datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "command": command,
            "seed": str(seed),
            "configuration": json.dumps(system.config.model_dump(mode="json")),
            "settings": json.dumps(settings),
            "operating_point": json.dumps(op.as_dict()),
            # also on the truth topic (with any set while running)
            "faults": json.dumps(
                gear_faults(system.config.gear_errors, op) + bearing_fault_records(system.config)
            ),
        }
    }


class BagSink:
    """The block topics of one namespace into a bag, logged at each block's publication instant
    (its end); ``/clock`` (simulated time, at the block's start) and ``/diagnostics`` (each
    status) when the encoder makes them. ``writer``: a :class:`BagWriter` (writes in the caller's
    thread) or a :class:`ProcessBagWriter` (in a process of its own: the node, ``simulate``)."""

    def __init__(self, writer: BagWriter | ProcessBagWriter, encoder: RosEncoder, *, namespace: str,
                 qos: QosSpec, diagnostics: bool = False) -> None:  # fmt: skip
        self.writer = writer
        self.encoder = encoder
        self.diagnostics = diagnostics
        ns = namespace.rstrip("/")
        self.names = {rel: f"{ns}/{rel}" for rel in block_topics()}
        for rel, type_name in block_topics().items():
            writer.add_topic(self.names[rel], type_name, qos)
        extra = ([DIAGNOSTICS_TOPIC] if diagnostics else []) + (
            [CLOCK_TOPIC] if encoder.settings.clock else []
        )
        for name, type_name in extra:
            writer.add_topic(name, type_name, QosSpec())
            self.names[name] = name
        self.history: list[dict] = []
        self._truncated = False
        self._contact = ContactTally()
        self._last_op: OperatingCondition | None = None
        self._pending: list[tuple[str, int, bytes]] = []  # the messages of the batch being written
        self._batch_end: RunBlock | None = None  # the last block staged

    def open(self, run: RunContext) -> None:
        pass

    def stage(self, blocks: list[RunBlock]) -> None:
        """Encode the blocks about to be written; their messages go to the writer together, after
        the last of them."""
        self.encoder.encode(blocks)
        self._flush()
        self._batch_end = blocks[-1]

    def write(self, rb: RunBlock) -> None:
        self._operating_point(rb.index, rb.block.t0, rb.op)
        self._contact.add(rb.block)
        for rel, data in self.encoder.messages(rb):
            log_ns = rb.stamp_ns if rel == CLOCK_TOPIC[0] else rb.end_ns
            self._pending.append((self.names[rel], log_ns, data))
        if self._batch_end is None or rb is self._batch_end:  # (a block not staged: at once)
            self._flush()

    def status(self, st: RunStatus) -> None:
        if self.diagnostics:
            self._flush()
            self.writer.write_many([(DIAGNOSTICS_TOPIC[0], st.stamp_ns, self.encoder.status(st))])

    def _flush(self) -> None:
        if self._pending:
            self.writer.write_many(self._pending)
            self._pending = []

    def _operating_point(self, block: int, t_s: float, op: OperatingCondition) -> None:
        """Note the operating point in force from ``block`` on (kept only when it changed)."""
        if op == self._last_op:
            return
        self._last_op = op
        if len(self.history) >= MAX_HISTORY:
            self._truncated = True
            return
        self.history.append({"block": block, "t_s": t_s, **op.as_dict()})

    def close(self) -> None:
        self._flush()
        meta = {"history": json.dumps(self.history), "truncated": str(self._truncated).lower()}
        contact = {k: str(v) for k, v in self._contact.take().items()}  # over the whole run
        self.writer.add_metadata("geardyn.operating_points", meta)
        self.writer.add_metadata("geardyn.contact", contact)
        self.writer.close()

    @property
    def paths(self):
        return self.writer.paths
