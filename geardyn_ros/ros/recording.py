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
from ..bag import BagWriter, QosSpec, ThreadedBagWriter
from ..core import GearSystem, OperatingCondition
from ..core.model import gear_faults
from .outputs import BLOCK_TOPICS

__all__ = ["MAX_HISTORY", "RunRecorder", "run_metadata"]

MAX_HISTORY = 10_000  # operating-point changes kept in the metadata (the state topic has all)


def run_metadata(
    *, source: str, system: GearSystem, settings: dict, op: OperatingCondition, seed: int, command: str,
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
            "faults": json.dumps(gear_faults(system.config.gear_errors, op)),  # also on the truth topic
        }
    }


class RunRecorder:
    """The block topics of one namespace (plus any extra topics) into a bag.

    ``threaded``: writes happen in a thread of their own (the node), else in the caller's.
    """

    def __init__(
        self,
        writer: BagWriter,
        *,
        namespace: str,
        qos: QosSpec,
        extra_topics: dict[str, tuple[str, QosSpec]] | None = None,
        threaded: bool = False,
    ) -> None:
        ns = namespace.rstrip("/")
        self.names = {rel: f"{ns}/{rel}" for rel in BLOCK_TOPICS}
        for rel, type_name in BLOCK_TOPICS.items():
            writer.add_topic(self.names[rel], type_name, qos)
        for name, (type_name, q) in (extra_topics or {}).items():
            writer.add_topic(name, type_name, q)
            self.names[name] = name
        self.writer = writer
        self._sink = ThreadedBagWriter(writer) if threaded else None
        self.history: list[dict] = []
        self._truncated = False
        self._last_op: OperatingCondition | None = None

    def operating_point(self, block: int, t_s: float, op: OperatingCondition) -> None:
        """Note the operating point in force from ``block`` on (kept only when it changed)."""
        if op == self._last_op:
            return
        self._last_op = op
        if len(self.history) >= MAX_HISTORY:
            self._truncated = True
            return
        self.history.append({"block": block, "t_s": t_s, **op.as_dict()})

    def write(self, items: list[tuple[str, int, bytes]]) -> None:
        """``(topic, log time [ns], CDR bytes)``; topics relative to the namespace or extra."""
        named = [(self.names[t], ns, data) for t, ns, data in items]
        if self._sink is not None:
            self._sink.write_many(named)
        else:
            for topic, ns, data in named:
                self.writer.write(topic, ns, data)

    def close(self) -> None:
        meta = {"history": json.dumps(self.history), "truncated": str(self._truncated).lower()}
        if self._sink is not None:
            self._sink.add_metadata("geardyn.operating_points", meta)
            self._sink.close()
        else:
            self.writer.add_metadata("geardyn.operating_points", meta)
            self.writer.close()

    @property
    def paths(self):
        return self.writer.paths
