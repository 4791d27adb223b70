"""A bag written by a process of its own (bag.ProcessBagWriter): the same file as in-process, checked
options, and a complete file whatever happens to the process that feeds it."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time

import pytest
from bagtools import decoded
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64

from geardyn_ros.bag import Bag, BagWriter, ProcessBagWriter
from geardyn_ros.child import TERM_GRACE_S


def _messages(n: int) -> list[tuple[str, int, bytes]]:
    return [("/x", k * 1_000_000, serialize_message(Float64(data=float(k)))) for k in range(n)]


def _write(writer, items, per_call: int = 7) -> None:
    writer.add_topic("/x", "std_msgs/msg/Float64")
    for i in range(0, len(items), per_call):
        writer.write_many(items[i : i + per_call])
    writer.add_metadata("test", {"a": "b"})
    writer.close()


def test_the_same_bag_as_written_in_process_split_parts_included(tmp_path):
    items = _messages(300)
    options = dict(chunk_size=4096, chunk_duration=0.05, split_duration=0.1,
                   metadata={"geardyn": {"source": "test"}})  # fmt: skip
    here = BagWriter(tmp_path / "here.mcap", **options)
    _write(here, items)
    there = ProcessBagWriter(tmp_path / "there.mcap", **options)
    assert there.paths == [tmp_path / "there_0.mcap"]  # before closing: the first part
    _write(there, items)
    assert [p.name for p in there.paths] == [p.name.replace("here", "there") for p in here.paths]
    assert len(there.paths) == 3
    assert decoded(there.paths) == decoded(here.paths)
    info = Bag(there.paths).info()
    assert info.message_count == 300
    assert info.chunks == Bag(here.paths).info().chunks


@pytest.mark.parametrize(
    ("options", "named"),
    [({"compression": "gzip"}, "compression = 'gzip'"), ({"chunk_size": 10}, "chunk_size = 10"),
     ({"split_duration": 0.0}, "split_duration = 0.0")],
)  # fmt: skip
def test_bad_options_are_refused_at_once(tmp_path, options, named):
    with pytest.raises(ValueError, match=named):
        ProcessBagWriter(tmp_path / "x.mcap", **options)
    with pytest.raises(ValueError, match="does not exist"):
        ProcessBagWriter(tmp_path / "no" / "x.mcap")


def test_a_failure_in_the_writer_is_raised_to_the_caller(tmp_path):
    w = ProcessBagWriter(tmp_path / "x.mcap")
    w.write_many([("/undeclared", 0, b"\0\1\0\0")])  # the writer process refuses it, and ends
    w._proc.join(timeout=60.0)
    with pytest.raises(RuntimeError, match="undeclared"):
        w.write_many([])
    assert Bag(tmp_path / "x.mcap").info().message_count == 0  # still a complete, readable file


_FEEDER = textwrap.dedent("""
    import os, signal, sys, time
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64
    from geardyn_ros.bag import ProcessBagWriter
    w = ProcessBagWriter(sys.argv[1], chunk_duration=10.0)
    w.add_topic("/x", "std_msgs/msg/Float64")
    for k in range(500):
        w.write_many([("/x", k * 1_000_000, serialize_message(Float64(data=float(k))))])
    time.sleep(0.5)  # the queue's thread has handed everything to the pipe
    print(w._proc.pid, flush=True)
    if sys.argv[2] == "kill":
        os.kill(os.getpid(), signal.SIGKILL)  # a crash: no close, no exit handlers
    if sys.argv[2] == "exit":
        sys.exit(0)  # an owner that forgets to close: the exit hooks run
    try:
        os.killpg(0, signal.SIGINT)  # a Ctrl-C at the terminal: the whole group
        time.sleep(0.5)
    except KeyboardInterrupt:  # the owner (the node) ends the bag on it
        pass
    w.close()
""")


@pytest.mark.parametrize("how", ["kill", "ctrl-c", "exit"])
def test_the_file_is_finished_when_the_feeder_crashes_or_is_interrupted(tmp_path, how):
    """Killed, the feeder leaves a complete file with every message it handed over (in-process, the
    chunk in progress would be lost); a Ctrl-C reaches the writer too, which leaves the end of the
    bag to its owner: the owner's close finishes it; an owner that exits without closing it closes
    it on the way out."""
    path = tmp_path / "x.mcap"
    proc = subprocess.run([sys.executable, "-c", _FEEDER, str(path), how], capture_output=True, text=True,
                          timeout=120, start_new_session=True)  # fmt: skip
    if how == "kill":
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 0, proc.stderr
    writer_pid = int(proc.stdout.split()[0])
    deadline = time.monotonic() + 30.0
    while _alive(writer_pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(writer_pid)
    info = Bag(path).info()  # complete: summary and index written (a cut file raises BagError)
    assert info.message_count == 500
    assert [m.data for m in decoded([path])["/x"]] == [float(k) for k in range(500)]


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(") ")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_sigterm_finishes_the_file_and_the_owner_is_told(tmp_path):
    """SIGTERM to the writer process alone, its owner idle: once nothing has come for TERM_GRACE_S,
    what it had is written, the file is finished, and the owner's next call says so instead of
    writing into the void."""
    import os

    w = ProcessBagWriter(tmp_path / "x.mcap")
    w.add_topic("/x", "std_msgs/msg/Float64")
    w.write_many(_messages(50))
    time.sleep(0.5)  # handed over
    t0 = time.monotonic()
    os.kill(w._proc.pid, signal.SIGTERM)
    w._proc.join(timeout=60.0)
    assert w._proc.exitcode == 0
    assert time.monotonic() - t0 >= TERM_GRACE_S - 0.5  # (while the owner might still be writing)
    with pytest.raises(RuntimeError, match="told to finish"):
        w.write_many(_messages(1))
    assert Bag(tmp_path / "x.mcap").info().message_count == 50
