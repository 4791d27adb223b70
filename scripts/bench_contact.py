#!/usr/bin/env python3
"""Benchmark of the unilateral contact: its cost where the teeth stay in contact, and with
separations, each beside the linear (LTV) model measured in the same run.

* contact kept: Example II-B at its default point (4875 rpm, 500 lb in), 10 ms blocks at
  51.2 kHz: the stepper's real-time factor with ``contact: nonlinear`` against ``contact: linear``,
  A/B interleaved (target: the ratio >= 0.95);
* separations: Example II-A at 100 lb in and 9400 rpm (teeth separate and strike again in every
  mesh cycle): the same two, the contact changes per second and the cost of one;
* coast strikes: the same with 5 um of backlash (double-sided impacts).

    python scripts/bench_contact.py [--json] [--blocks 200] [--rounds 15]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time

from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example

BLOCK = 512


def _case(system: GearSystem, op: OperatingCondition, blocks: int, rounds: int) -> dict:
    """Both contact models stepped side by side after a warm-up (kernels loaded, the contact states
    met so far built): ``rounds`` turns of ``blocks`` blocks each, alternating which goes first (the
    host's load drifts alike for both); medians of the per-turn real-time factors."""
    steppers = {c: Stepper(system, OperatingCondition(**{**op.as_dict(), "contact": c}))
                for c in ("linear", "nonlinear")}  # fmt: skip
    for st in steppers.values():
        for _ in range(20):
            st.advance(BLOCK)
    rtf = {c: [] for c in steppers}
    events = []
    for r in range(rounds):
        for c in ("linear", "nonlinear") if r % 2 else ("nonlinear", "linear"):
            st = steppers[c]
            e0 = st.contact_events
            t0 = time.perf_counter()
            for _ in range(blocks):
                st.advance(BLOCK)
            wall = time.perf_counter() - t0
            rtf[c].append(blocks * BLOCK / st.sample_rate / wall)
            if c == "nonlinear":
                events.append((st.contact_events - e0) / (blocks * BLOCK / st.sample_rate))
    rtf_lin, rtf_non = statistics.median(rtf["linear"]), statistics.median(rtf["nonlinear"])
    per_s = statistics.median(events)
    extra = 1.0 / rtf_non - 1.0 / rtf_lin  # wall s per simulated s spent on the contact
    return {
        "rtf_linear": rtf_lin, "rtf_nonlinear": rtf_non, "ratio": rtf_non / rtf_lin,
        "contact_changes_per_s": per_s, "us_per_change": 1e6 * extra / per_s if per_s else math.nan,
    }  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--blocks", type=int, default=200, help="10 ms blocks per turn where contact is kept")
    ap.add_argument("--rounds", type=int, default=15, help="A/B turns (medians)")
    args = ap.parse_args()

    ii_b = GearSystem.from_config(load_example("example_ii_b"))
    ii_a_cfg = load_example("example_ii_a")
    ii_a = GearSystem.from_config(ii_a_cfg)
    tight = ii_a_cfg.model_copy(update={"pair": ii_a_cfg.pair.model_copy(update={"backlash_m": 5e-6})})
    light = {"speed": 9400 * math.pi / 30, "torque": 11.3}
    res = {
        "host_cpus": os.cpu_count(),
        "kept": _case(ii_b, OperatingCondition.from_config(ii_b.config), args.blocks, args.rounds),
        "separations": _case(ii_a, OperatingCondition.from_config(ii_a_cfg, **light), 5, 3),
        "coast_strikes": _case(GearSystem.from_config(tight), OperatingCondition.from_config(tight, **light),
                               5, 3),
    }  # fmt: skip
    if args.json:
        print(json.dumps(res, indent=1))
        return
    k = res["kept"]
    print(f"contact kept (II-B defaults): RTF linear {k['rtf_linear']:.1f}, "
          f"nonlinear {k['rtf_nonlinear']:.1f}, "
          f"ratio {k['ratio']:.3f} (target >= 0.95)")
    for name, label in (("separations", "separations (II-A, 100 lb in, 9400 rpm)"),
                        ("coast_strikes", "coast strikes (the same, 5 um backlash)")):  # fmt: skip
        c = res[name]
        print(f"{label}: RTF linear {c['rtf_linear']:.1f}, nonlinear {c['rtf_nonlinear']:.2f} "
              f"(ratio {c['ratio']:.3f}); {c['contact_changes_per_s']:.0f} contact changes per s, "
              f"{c['us_per_change']:.0f} us each")


if __name__ == "__main__":
    main()
