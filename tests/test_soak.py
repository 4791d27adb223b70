"""The soak benchmark's 60-second version (scripts/soak_node.py): the node in real time with
recording split by duration and Rerun to a file. Timing figures (deadline misses, lateness) are
reported by the script, not asserted here (the machines are shared); what must hold on any machine
is asserted: the node ends cleanly, every bag part is complete with the sequence numbers gap-free
across the split, and no block data piles up in memory.

Memory: the node's own resident memory must stay within the 5 % target. Rerun logs in a process
of its own, whose memory grows by about 0.5 MB a second (the Rerun SDK 0.41's native memory under
this logging pattern, upstream rerun-io/rerun#12623; docs/performance.md): the script reports the
helper processes' memory beside the node's, and that is not asserted."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("rosbags")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "soak_node.py"


@pytest.mark.slow
@pytest.mark.serial
def test_a_minute_of_real_time_with_split_recording_and_rerun():
    run = subprocess.run([sys.executable, str(SCRIPT), "--seconds", "60", "--split-seconds", "20", "--json"],
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    res = json.loads(run.stdout)
    assert res["exit_status"] == 0, run.stderr[-2000:]
    assert res["bag_complete"], res["part_sequenced_messages"]
    assert res["bag_parts"] >= 3
    assert not res["sequence_gaps"]
    assert res["blocks_recorded"] == 6000  # max_duration 60 s: every block, the last one too
    assert res["memory_growth"] <= 0.05, res
    assert res["rrd_mb"] > 1.0
    assert len(res["miss_times_s"]) == res["deadline_misses"]  # when each miss came (the count is not asserted)
    # the host's own wake-up latency beside it: a probe line a second on every CPU, and for each miss
    # the worst lateness the probes saw in its status period
    host = res["host"]
    assert {h["cpu"] for h in host["probes"]} == set(os.sched_getaffinity(0))
    assert host["seconds_probed"] >= 55 * len(host["probes"])
    assert len(res["miss_host_ms"]) == res["deadline_misses"]
