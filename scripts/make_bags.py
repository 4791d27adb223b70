"""Regenerate the sample bags in bags/ and bags/README.md (the exact command of each bag).

    .venv/bin/python scripts/make_bags.py

Each bag is written by ``geardyn simulate --out FILE.mcap``: the node's topics, offline, in
simulated time starting at 0. The paper's operating point of Example II is 500 lb in of pinion
torque (56.492 N m), 4875 rpm and 140 degF (60 degC) oil, the built-in default of both
Example II configurations.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from pathlib import Path

from geardyn_ros.core.units import LBF_IN

ROOT = Path(__file__).resolve().parent.parent
BAGS = ROOT / "bags"

SAMPLES = [
    (
        "example_ii_a_500lbin.mcap",
        "Example II-A (long tip relief) at the paper's operating point: 500 lb in, 4875 rpm, 140 degF, "
        "Benedict-Kelley friction; 0.5 s from the periodic steady state.",
        ["--example", "example_ii_a", "--duration", "0.5"],
    ),
    (
        "example_ii_b_500lbin.mcap",
        "Example II-B (short tip relief, designed for 500 lb in) at the same operating point; 0.5 s.",
        ["--example", "example_ii_b", "--duration", "0.5"],
    ),
    (
        "example_ii_b_torque_ramp.mcap",
        "Example II-B, torque ramped linearly from 100 to 900 lb in between 0.05 s and 0.55 s at 4875 rpm "
        "(one step per 10 ms block, the transient included); 0.6 s.",
        ["--example", "example_ii_b", "--duration", "0.6", "--torque-nm", f"{100 * LBF_IN:.6f}",
         "--ramp-torque-to", f"{900 * LBF_IN:.6f}", "--ramp-start", "0.05", "--ramp-end", "0.55"],
    ),
    (
        "example_ii_b_cracked_pinion.mcap",
        "Example II-B as `example_ii_b_500lbin.mcap`, with a 1 mm root crack (45 deg) on pinion tooth 3 "
        "(`example_ii_b_cracked_pinion.yaml`): the fault recurs once per pinion revolution (28 mesh "
        "cycles); `/gearbox/truth` names it and the teeth in contact every block; 0.5 s.",
        ["--config", "bags/example_ii_b_cracked_pinion.yaml", "--duration", "0.5"],
    ),
    (
        "example_ii_b_runup_cracked.mcap",
        "A run-up of the cracked Example II-B (`example_ii_b_cracked_pinion.yaml`) from 3000 to 4875 rpm "
        "in 0.5 s at 500 lb in (docs/operating-points.md): the speed, the mesh frequency and the shaft "
        "angle follow the ramp block by block, the tach edges crowd together, the crack still meets the "
        "mesh once per pinion revolution; for order tracking (scripts/runup_example.py).",
        ["--config", "bags/example_ii_b_cracked_pinion.yaml", "--run-up", "3000:4875:0.5",
         "--duration", "0.5"],
    ),
    (
        "example_ii_b_outer_race.mcap",
        "Example II-B at the paper's operating point with a spall 0.2 mm wide and 0.1 mm deep on the outer "
        "race of the pinion's SKF 6205, at the centre of the load zone (docs/bearings.md): the impacts at "
        "BPFO (291 Hz, 1.5 % slip) on `/gearbox/sensors/accelerometer/pinion_bearing`, the defect in "
        "`/gearbox/truth` every block; for envelope analysis (scripts/bearing_example.py); 0.5 s.",
        ["--example", "example_ii_b", "--duration", "0.5", "--bearing-faults",
         "[{kind: outer_race, bearing: pinion, width_m: 0.0002, depth_m: 0.0001}]"],
    ),
]
CRACKED = {"tooth_faults": [{"kind": "root_crack", "gear": "pinion", "tooth": 3, "crack_depth_m": 1.0e-3,
                             "crack_angle_rad": 0.7853981633974483}]}  # fmt: skip


def write_cracked_config() -> None:
    """The configuration of the cracked-tooth bag: built-in Example II-B plus the fault."""
    import yaml

    from geardyn_ros.core import load_example

    cfg = load_example("example_ii_b").model_dump(mode="json")
    cfg["gear_errors"] = {**cfg["gear_errors"], **CRACKED}
    text = ("# Example II-B with a 1 mm root crack at 45 deg on pinion tooth 3 (scripts/make_bags.py)\n"
            + yaml.safe_dump(cfg, sort_keys=False))  # fmt: skip
    (BAGS / "example_ii_b_cracked_pinion.yaml").write_text(text)


def main() -> int:
    BAGS.mkdir(exist_ok=True)
    write_cracked_config()
    geardyn = [sys.executable, "-m", "geardyn_ros"]
    lines = [
        "# Sample bags",
        "",
        "Small recordings made by the project itself with `geardyn simulate --out FILE.mcap` (the node's",
        "topics in simulated time from 0 s; rosbag2 MCAP layout, zstd chunks). Each embeds its model",
        "configuration and settings: `geardyn bag info FILE` shows them, `geardyn replay FILE` plays the",
        "bag through a ROS graph, and `geardyn simulate --from-bag FILE --out again.mcap` re-runs it.",
        "Regenerate all of them with `.venv/bin/python scripts/make_bags.py`.",
        "",
    ]
    for name, text, args in SAMPLES:
        out = BAGS / name
        cmd = ["simulate", *args, "--out", f"bags/{name}"]
        subprocess.run([*geardyn, *cmd, "--json"], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
        shown = subprocess.run([*geardyn, "bag", "info", str(out), "--json"], check=True, capture_output=True)
        info = json.loads(shown.stdout)
        lines += [
            f"## `{name}`",
            "",
            text,
            "",
            "```",
            shlex.join(["geardyn", *cmd]),
            "```",
            "",
            f"{info['size_bytes'] / 1e6:.2f} MB, {info['message_count']} messages, "
            f"log times {info['start_s']:.2f} to {info['end_s']:.2f} s:",
            "",
            "| topic | type | messages |",
            "|---|---|---|",
            *[f"| `{t['name']}` | `{t['type']}` | {t['count']} |" for t in info["topics"]],
            "",
        ]
        print(f"{name}: {info['size_bytes'] / 1e6:.2f} MB")
    (BAGS / "README.md").write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
