#!/usr/bin/env python3
"""Where the node's time goes: its block loop in this process, stage by stage and topic by topic.

Builds the node itself (``GearboxNode`` with its defaults, plus ``--record`` / ``--rerun FILE.rrd``
as asked) but drives its engine here, unpaced, and times every stage of every block with the
thread's CPU clock: the physics (the stepper), the sensors, the encoding of each topic's messages
(building the message and serialising it), publishing each topic, handing the block to the bag
writer and to the Rerun sink, and — run in this thread instead of their own, so their cost is
counted — the bag writer and the Rerun logging themselves. ``--subscriber`` starts a second
process that subscribes to every topic (raw, no deserialisation), as a consumer would.

Prints microseconds per block and percent of one core in real time (the block's duration):

    python scripts/profile_node.py [--seconds 5] [--record] [--rerun] [--subscriber] [--paced] [--json]
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import functools
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from rclpy.parameter import Parameter

SUBSCRIBER = Path(__file__).with_name("subscribe_all.py")  # a raw subscriber on every topic


class Stages:
    """CPU seconds of this thread by stage name."""

    def __init__(self) -> None:
        self.cpu: collections.Counter[str] = collections.Counter()
        self.calls: collections.Counter[str] = collections.Counter()

    @contextlib.contextmanager
    def time(self, name: str):
        t0 = time.thread_time()
        try:
            yield
        finally:
            self.cpu[name] += time.thread_time() - t0
            self.calls[name] += 1

    def wrap(self, owner, attr: str, name: str) -> None:
        """Time every call of ``owner.attr`` (nested calls are counted in both stages)."""
        fn = getattr(owner, attr)

        @functools.wraps(fn)
        def timed(*args, **kwargs):
            with self.time(name):
                return fn(*args, **kwargs)

        setattr(owner, attr, timed)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds (default 5)")
    ap.add_argument("--record", action="store_true", help="record every topic (zstd)")
    ap.add_argument("--rerun", action="store_true", help="log to Rerun, to a .rrd file")
    ap.add_argument("--subscriber", action="store_true", help="a second process subscribes to every topic")
    ap.add_argument("--paced", action="store_true", help="one block per block duration (sleeping between"
                    " blocks, as the node does): the cost with caches gone cold")
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = ap.parse_args()

    from geardyn_ros.ros import messages as conv
    from geardyn_ros.ros import outputs
    from geardyn_ros.ros.node import GearboxNode

    tmp = Path(tempfile.mkdtemp(prefix="geardyn-profile-"))
    overrides = [Parameter("prebuild", value=False)]
    if args.record:
        overrides.append(Parameter("record", value=str(tmp / "run.mcap")))
    if args.rerun:
        overrides.append(Parameter("rerun", value=str(tmp / "run.rrd")))
    rclpy.init()
    sub = None
    if args.subscriber:
        sub = subprocess.Popen([sys.executable, str(SUBSCRIBER)], stdout=subprocess.PIPE, text=True)
        sub.stdout.readline()
    node = GearboxNode(namespace="/gearbox", parameter_overrides=overrides)
    st = Stages()
    engine = node.engine
    st.wrap(engine.stepper, "advance_blocks", "physics")
    st.wrap(engine.sensors, "process", "sensors")
    st.wrap(engine.sensors, "tach", "sensors: tachometer")
    for fn in ("tach_pulses", "gearbox_state", "ground_truth"):
        st.wrap(conv, fn, f"encode: {fn}")
    st.wrap(conv.BlockLayout, "messages", "encode: SignalBlocks, joint_states, wrenches")
    st.wrap(outputs, "serialize_message", "encode: serialize_message")
    pubs = node.publisher.pubs
    for rel, pub in pubs.items():
        st.wrap(pub, "publish", f"publish: {rel}")
    sinks = {"ROS publisher": node.publisher}
    if node.recorder is not None:
        st.wrap(node.recorder.writer, "write_many", "bag: hand-over to its writer process")
        sinks["bag sink"] = node.recorder
    if node.viz is not None:
        rerun = node.viz.sink  # the sink behind its thread
        sinks["Rerun sink"] = rerun
    if sub is not None:  # wait until the subscriber has matched every topic
        t0 = time.monotonic()
        while node.publisher.subscriptions() < len(outputs.block_topics()) and time.monotonic() - t0 < 20:
            rclpy.spin_once(node, timeout_sec=0.05)

    context = engine.context(realtime=True)
    for s in sinks.values():
        s.open(context)
    n_blocks = round(args.seconds / node.settings.block_seconds)
    wall0, cpu0 = time.monotonic(), time.thread_time()
    per_block = []
    for _ in range(n_blocks):
        t0 = time.thread_time()
        with st.time("engine step (physics + sensors)"):
            rb = engine.step()
        with st.time("encode: all messages"):
            msgs = node.publisher.encoder.messages(rb)
        for name, sink in sinks.items():
            with st.time(f"sink: {name}"):
                sink.write(rb)
        per_block.append(time.thread_time() - t0)
        if args.paced:
            time.sleep(max(wall0 + len(per_block) * node.settings.block_seconds - time.monotonic(), 0.0))
    cpu, wall = time.thread_time() - cpu0, time.monotonic() - wall0
    node.stop()  # (its worker never ran: it closes the sinks)
    node.destroy_node()
    rclpy.try_shutdown()
    if sub is not None:
        sub.terminate()
        sub.wait()

    block_s = node.settings.block_seconds
    rows = {name: {"us_per_block": 1e6 * sec / n_blocks, "core_percent": 100 * sec / (n_blocks * block_s),
                   "calls_per_block": st.calls[name] / n_blocks}
            for name, sec in sorted(st.cpu.items(), key=lambda kv: -kv[1])}  # fmt: skip
    out = {
        "seconds": args.seconds, "blocks": n_blocks, "messages_per_block": len(msgs),
        "record": args.record, "rerun": args.rerun, "subscriber": args.subscriber,
        "total_core_percent": 100 * cpu / (n_blocks * block_s), "wall_s": wall,
        "physics_share": st.cpu["physics"] / cpu, "stages": rows,
    }  # fmt: skip
    if args.json:
        print(json.dumps(out, indent=2))
        return
    chosen = (("record", args.record), ("rerun", args.rerun), ("subscriber", args.subscriber))
    flags = ", ".join(f for f, on in chosen if on) or "no sinks but ROS"
    print(f"node block loop, {n_blocks} blocks ({flags}); {len(msgs)} messages per block")
    print(f"  total {out['total_core_percent']:.1f} % of one core in real time; "
          f"physics {100 * out['physics_share']:.1f} % of it")
    for name, r in rows.items():
        print(f"  {name:<44s} {r['us_per_block']:8.0f} us/block {r['core_percent']:6.2f} %"
              f"  ({r['calls_per_block']:.0f} calls/block)")


if __name__ == "__main__":
    main()
