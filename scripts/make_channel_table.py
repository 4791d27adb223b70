"""Write docs/channels.md from the channel registry (geardyn_ros.core.channels).

    python scripts/make_channel_table.py          # rewrite the page
    python scripts/make_channel_table.py --check  # exit 1 if the page is out of date
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from geardyn_ros.core.channels import CHANNELS

PAGE = Path(__file__).resolve().parents[1] / "docs" / "channels.md"


def table() -> str:
    lines = [
        "# Channels",
        "",
        "Every channel a run produces (generated from `geardyn_ros/core/channels.py` by",
        "`python scripts/make_channel_table.py`; a test keeps it current). Topics are relative to the",
        "node's namespace (`/gearbox`) and carry geardyn_msgs/SignalBlock; vectors are in the model",
        "frame of [model.md](model.md). `{i}` is the pair slot (0: the oldest pair in mesh).",
        "",
        "| channel | unit | source | topic | Rerun panel | description |",
        "|---|---|---|---|---|---|",
    ]
    for c in CHANNELS.values():
        topic, view = c.topic or "–", c.view or "–"
        lines.append(f"| `{c.name}` | {c.unit} | {c.source} | {topic} | {view} | {c.description} |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    text = table()
    if args.check:
        return 0 if PAGE.read_text() == text else 1
    PAGE.write_text(text)
    print(f"wrote {PAGE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
