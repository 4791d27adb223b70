"""``geardyn validate``: re-run the paper's studies into a report with figures and checks."""

from __future__ import annotations

from pathlib import Path

from .base import Command


def arguments(p) -> None:
    p.add_argument("--out", type=Path, default=Path("validation"), help="report directory (./validation)")
    p.add_argument("--quick", action="store_true", help="a reduced set that runs in a few minutes")


def run(args) -> int:
    from ..validate import run as validate

    report = validate(args.out, quick=args.quick)
    n = report.counts
    print(f"geardyn validate: {n['pass']} pass, {n['differs']} differ (known), {n['fail']} fail; "
          f"report in {args.out / 'report.md'}")  # fmt: skip
    return 1 if report.failed else 0


COMMAND = Command("validate", "re-run the paper's studies: a report with figures and checks", arguments, run)
