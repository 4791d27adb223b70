"""Checks against the paper, and the report that holds them (Markdown, PNG figures, JSON).

A check compares one value of this model with the paper's value or stated trend, within a
tolerance fixed in advance. Its verdict is ``pass``, ``fail``, or ``differs``: a known
difference, out of tolerance for a reason the check states (e.g. the analytic stiffness is
below the paper's finite-element one). A known difference is reported with its size and does
not fail the run; an unexpected miss does. A known difference that comes back within tolerance
is reported as a pass.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

__all__ = ["Check", "Report", "Section"]


@dataclasses.dataclass
class Check:
    id: str
    title: str
    value: float | str
    paper: float | str  # the paper's value, or its stated trend
    tolerance: str  # what counts as reproducing it
    ok: bool  # within tolerance / trend holds
    unit: str = ""
    known_difference: str | None = None  # why a miss is expected (None: a miss is a failure)
    note: str = ""

    @property
    def difference(self) -> str:
        """model / paper - 1, where both are numbers (the size of a difference)."""
        if isinstance(self.value, float | int) and isinstance(self.paper, float | int) and self.paper:
            return f"{100 * (self.value / self.paper - 1):+.1f} %"
        return ""

    @property
    def verdict(self) -> str:
        if self.ok:
            return "pass"
        return "differs" if self.known_difference else "fail"

    def line(self) -> str:
        v = f"{self.value:.4g}" if isinstance(self.value, float) else str(self.value)
        p = f"{self.paper:.4g}" if isinstance(self.paper, float) else str(self.paper)
        unit = f" {self.unit}" if self.unit else ""
        return f"{self.verdict.upper():7} {self.id}: {self.title} — model {v}{unit}, paper {p}{unit} ({self.tolerance})"

    def to_json(self) -> dict:
        return {**dataclasses.asdict(self), "verdict": self.verdict, "difference": self.difference}


@dataclasses.dataclass
class Section:
    title: str
    text: str = ""
    figures: list[tuple[str, str]] = dataclasses.field(default_factory=list)  # (file, caption)
    checks: list[Check] = dataclasses.field(default_factory=list)
    seconds: float = 0.0


@dataclasses.dataclass
class Report:
    quick: bool
    sections: list[Section] = dataclasses.field(default_factory=list)
    header: str = ""

    @property
    def checks(self) -> list[Check]:
        return [c for s in self.sections for c in s.checks]

    @property
    def counts(self) -> dict[str, int]:
        return {v: sum(c.verdict == v for c in self.checks) for v in ("pass", "differs", "fail")}

    @property
    def failed(self) -> list[Check]:
        return [c for c in self.checks if c.verdict == "fail"]

    def write(self, out: Path) -> None:
        counts = self.counts
        lines = [
            "# geardyn_ros against He, Gunda & Singh (J. Sound Vib. 301, 2007)",
            "",
            self.header,
            "",
            f"**{counts['pass']} checks pass, {counts['differs']} differ from the paper for a known, stated "
            f"reason, {counts['fail']} fail** ({'quick' if self.quick else 'full'} run).",
            "",
            "| verdict | check | model | paper | difference | tolerance |",
            "|---|---|---|---|---|---|",
        ]
        for c in self.checks:
            v = f"{c.value:.4g}" if isinstance(c.value, float) else str(c.value)
            p = f"{c.paper:.4g}" if isinstance(c.paper, float) else str(c.paper)
            u = f" {c.unit}" if c.unit else ""
            cells = [c.verdict, f"{c.id}: {c.title}", f"{v}{u}", f"{p}{u}", c.difference, c.tolerance]
            lines.append("| " + " | ".join(x.replace("|", "\\|") for x in cells) + " |")
        lines.append("")
        for s in self.sections:
            lines += [f"## {s.title}", "", s.text.strip(), ""]
            for file, caption in s.figures:
                lines += [f"![{caption}]({file})", "", f"*{caption}*", ""]
            for c in s.checks:
                lines.append(f"- **{c.verdict}** — {c.id}: {c.title}. {c.note}".rstrip())
                if c.verdict == "differs":
                    lines.append(f"  Known difference ({c.difference or c.value}): {c.known_difference}")
            lines += ["", f"({s.seconds:.1f} s)", ""]
        (out / "report.md").write_text("\n".join(lines))
        summary = {
            "quick": self.quick,
            "counts": counts,
            "checks": [c.to_json() for c in self.checks],
            "sections": [
                {"title": s.title, "seconds": s.seconds, "figures": [f for f, _ in s.figures]}
                for s in self.sections
            ],
        }
        (out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
