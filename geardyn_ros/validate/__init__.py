"""``geardyn validate``: the paper's studies re-run, as a Markdown report with figures and JSON."""

from __future__ import annotations

import time
from pathlib import Path

from .report import Check, Report, Section

__all__ = ["Check", "Report", "Section", "run"]


def run(out: str | Path, *, quick: bool = False, echo=print) -> Report:
    """Run every study into ``out`` (created); ``echo`` gets one line per check."""
    from .. import __version__
    from .studies import STUDIES, Context

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ctx = Context(out=out, quick=quick)
    t0 = time.perf_counter()
    report = Report(quick=quick)
    for study in STUDIES:
        t = time.perf_counter()
        sec = study(ctx)
        sec.seconds = time.perf_counter() - t
        report.sections.append(sec)
        for c in sec.checks:
            echo(c.line())
    report.header = (
        f"geardyn_ros {__version__}, `geardyn validate{' --quick' if quick else ''}`, "
        f"{time.perf_counter() - t0:.0f} s. Every value SI; figures carry the paper's units on a second axis. "
        "Verdicts: *pass* — reproduces the paper within the stated tolerance; *differs* — out of tolerance for "
        "the stated, known reason (reported with its size, not loosened); *fail* — an unexpected miss."
    )
    report.write(out)
    return report
