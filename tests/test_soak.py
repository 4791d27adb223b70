"""The soak benchmark's 60-second version (scripts/soak_node.py): the node in real time with
recording split by duration and Rerun to a file. Timing figures (deadline misses, lateness) are
reported by the script, not asserted here (the machines are shared); what must hold on any machine
is asserted: the node ends cleanly, every bag part is complete with the sequence numbers gap-free
across the split, and no block data piles up in memory.

Memory: without Rerun the node's resident memory is flat to the megabyte; the Rerun SDK (0.41)
retains about 0.3 MB per second of logging whatever the sink does (measured, see
docs/performance.md), so the bound here is one that data piling up (a block queue: 100 blocks of
~150 kB a second) would break within seconds, not the 5 % target the benchmark reports against."""

import json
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
    assert res["memory_growth"] <= 0.15, res
    assert res["rrd_mb"] > 1.0
