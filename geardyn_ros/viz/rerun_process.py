"""The node's Rerun sink in a process of its own.

Logging a block to Rerun (decimation, spectra, the gear drawing, the state panel, and rerun-sdk's
own Python side) costs about 0.9 ms a 10 ms block at the defaults, in a hot loop: more than the
physics, the sensors and the encoding together. In a thread of the node it held the interpreter
the stepping thread needs, and a block's deadline waited for it. Here the node hands each block
to a bounded queue; a feeder thread sends it down a pipe (its record, and the channels the views
read as one array's bytes, 135 kB at the defaults); and a spawned process builds the views on
another core. When the views cannot keep up, blocks are dropped from them (``dropped``): the node
never waits for a viewer.

The process ignores SIGINT (the node decides when the run ends), and after a SIGTERM to the whole
group it waits for the node's last blocks, as the bag writer does (``child.Helper``). It ends with
the node however the node ends (the parent-death signal), first logging what it was sent and
closing the recording, so an ``.rrd`` file is complete. It owns the web viewer of a ``serve``
target.
"""

from __future__ import annotations

import contextlib
import dataclasses
from functools import lru_cache

import numpy as np

from ..background import Background
from ..child import Helper, reply, send, spawn
from ..core.block import Block
from ..core.config import GearboxConfig
from ..engine import RunBlock, RunContext
from .rerun_sink import RerunSettings, channels_read

__all__ = ["ProcessRerunSink"]

_START_TIMEOUT_S = 120.0  # the process imports the package and Rerun, and builds the gear system
_CLOSE_TIMEOUT_S = 60.0  # the blocks still queued, logged, and the recording flushed


class ProcessRerunSink:
    """A :class:`~geardyn_ros.viz.rerun_sink.RerunSink` of ``config`` sending to ``target`` (see
    :func:`~geardyn_ros.viz.rerun_sink.open_recording`), in a spawned process. The recording is
    open when this returns: a target that cannot be opened raises ValueError here, with the
    reason. ``max_pending``: blocks queued at most before new ones are dropped from the view."""

    def __init__(self, config: GearboxConfig, target: str, settings: RerunSettings, *, time_kind: str,
                 recording_id: str, max_pending: int = 50) -> None:  # fmt: skip
        self._proc, self._outbox, self._replies = spawn(_serve, "geardyn-rerun", config, target, settings,
                                                        time_kind, recording_id)  # fmt: skip
        first = reply(self._replies, _START_TIMEOUT_S)
        if first is None or first[0] != "ready":
            self._proc.join(timeout=5.0)
            if first is not None and first[0] == "invalid":
                raise ValueError(first[1])
            raise RuntimeError(f"the Rerun process did not start: {first[1] if first else 'no reply'}")
        self._feeder = Background("geardyn-rerun-feeder", max_pending=max_pending, drop_when_full=True)
        self._closed = False
        self._names: tuple[str, ...] = ()  # the channels of the blocks so far ...
        self._read: tuple[str, ...] = ()  # ... and those the sink reads, sent

    @property
    def dropped(self) -> int:
        """Blocks left out of the view because it was behind."""
        return self._feeder.dropped

    def open(self, run: RunContext) -> None:
        pass

    def write(self, rb: RunBlock) -> None:
        if self._closed:
            raise RuntimeError("the Rerun sink is closed")
        self._feeder.submit(lambda: self._send(rb.block, rb.stamp_ns))  # (raises what the feeder met)

    def _send(self, block: Block, stamp_ns: int) -> None:
        """(feeder thread) The block's header — its times, the record without the model in force (which
        would take the whole gear system with it), the channel names when they change — then the
        channels the sink reads, as one array's bytes: pickling the block's own columns (views of
        its table) cost 0.2 ms, four times this. A failure of the process is raised here, and so on
        the next :meth:`write`."""
        if self._replies.poll():  # the process only ever speaks here to fail
            raise RuntimeError(f"the Rerun view failed: {self._replies.recv()[1]}")
        names = tuple(block.channels)
        if names != self._names:
            self._names, self._read = names, tuple(channels_read(names))
            header_names = self._read
        else:
            header_names = None
        record = block.record
        m = record.ltv_model  # (its natural frequencies are the views' own: rebuilt there, as it was)
        model = None if m is None else (m.slot_faults, m.regime)
        record = dataclasses.replace(record, ltv_model=None)
        data = np.array([block.channels[c] for c in self._read], dtype=float)
        header = (block.t0, block.sample_rate, block.sequence, record, model, stamp_ns, header_names)
        send(self._outbox, header)
        self._outbox.send_bytes(data)

    def close(self) -> None:
        """Log everything queued, close the recording and end the process. Safe to call twice; a
        failure of the views is raised once the process has ended."""
        if self._closed:
            return
        self._closed = True
        failed = None
        try:
            self._feeder.submit(lambda: send(self._outbox, None))
            self._feeder.close(timeout=_CLOSE_TIMEOUT_S)
        except RuntimeError as err:  # the feeder failed: the process ends without its last blocks
            failed = err
        self._outbox.close()
        last = reply(self._replies, _CLOSE_TIMEOUT_S)
        self._proc.join(timeout=10.0)
        if last is not None and last[0] == "error":
            raise RuntimeError(f"the Rerun view failed: {last[1]}")
        if failed is not None:
            raise failed


def _serve(config: GearboxConfig, target: str, settings: RerunSettings, time_kind: str, recording_id: str,
           inbox, replies, parent: int) -> None:  # pragma: no cover - child
    helper = Helper(parent)
    from ..core import GearSystem
    from .rerun_sink import RerunSink, open_recording

    try:
        system = GearSystem.from_config(config)
        rec, server = open_recording(target, system, recording_id=recording_id)
    except ValueError as err:
        replies.send(("invalid", str(err)))
        return
    except BaseException as err:
        replies.send(("error", f"{type(err).__name__}: {err}"))
        return

    @lru_cache(maxsize=16)
    def natural_frequencies(op, model: tuple | None) -> tuple[float, ...]:  # (the records came without it)
        return () if model is None else system.model(op, *model).natural_frequency_tuple

    in_force: list[tuple | None] = [None]  # (slot faults, contact state) of the block being logged
    sink = RerunSink(system, rec, settings, time_kind=time_kind,
                     natural_frequencies=lambda r: natural_frequencies(r.op, in_force[0]))  # fmt: skip
    replies.send(("ready",))
    names: tuple[str, ...] = ()
    try:
        for header in helper.incoming(inbox):
            try:
                data = inbox.recv_bytes()  # (the header's block)
            except EOFError:
                break
            t0, rate, sequence, record, model, stamp_ns, sent = header
            names = sent if sent is not None else names
            rows = np.frombuffer(data).reshape(len(names), -1)
            block = Block(t0=t0, sample_rate=rate, channels=dict(zip(names, rows, strict=True)),
                          sequence=sequence, record=record)  # fmt: skip
            in_force[0] = model  # (and of the last, for the spectrum at the close)
            sink.log_block(block, stamp_ns)
        sink.close()
        replies.send(("closed",))
    except BaseException as err:
        with contextlib.suppress(BaseException):
            sink.close()  # what was logged stays readable
        with contextlib.suppress(OSError):
            replies.send(("error", f"{type(err).__name__}: {err}"))
    finally:
        if server is not None:
            server.terminate()

