"""The documentation cannot drift from the software: every `geardyn` invocation shown in the
README and docs/ parses with the current CLI (synopsis lines: every option they name exists), the
channel table is the registry's, links resolve inside the repository, and the README's Python
example runs."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from geardyn_ros.cli import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", ROOT / "bags" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def code_lines(page: Path):
    """(line number, text) of every line inside ``` fences."""
    inside = False
    for i, line in enumerate(page.read_text().splitlines(), 1):
        if line.lstrip().startswith("```"):
            inside = not inside
        elif inside:
            yield i, line


def invocations():
    out = []
    for page in PAGES:
        for i, line in code_lines(page):
            m = re.match(r"\s*(?:\.venv/bin/)?geardyn (\S.*)$", line)
            if m:
                text = re.split(r"\s+#\s", m.group(1))[0].rstrip(" &\\")
                out.append(pytest.param(text, id=f"{page.relative_to(ROOT)}:{i}"))
    return out


def _subparser(argv: list[str]):
    """The parser of the (sub)command named at the start of argv."""
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    sub = action.choices[argv[0]]
    if argv[0] == "bag":
        sub = next(a for a in sub._actions if a.dest == "bag_command").choices[argv[1]]
    return sub


@pytest.mark.parametrize("text", invocations())
def test_documented_invocation_parses(text):
    argv = shlex.split(text)
    assert argv[0] in {c.name for c in COMMANDS}, f"no command {argv[0]!r}"
    if "--ros-args" in argv:
        argv = argv[: argv.index("--ros-args")]
    if re.search(r"\[|\||\.\.\.|[A-Z]{2,}(?![a-z])", text):  # a synopsis: the options must exist
        known = _subparser(argv)._option_string_actions
        for flag in re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", text):
            assert flag in known or flag == "--ros-args", f"{flag} is not an option of geardyn {argv[0]}"
        return
    try:
        build_parser().parse_args(argv)
    except SystemExit as err:
        pytest.fail(f"geardyn {text}: does not parse (exit {err.code})")


def test_there_are_invocations_in_every_main_page():
    pages = {p for p in invocations() for p in [p.id.split(":")[0]]}
    for page in ("README.md", "docs/cli.md", "docs/node.md", "docs/bags.md", "docs/sweeps.md"):
        assert page in pages, page


def test_channel_table_is_the_registry():
    res = subprocess.run([sys.executable, str(ROOT / "scripts" / "make_channel_table.py"), "--check"])
    assert res.returncode == 0, "docs/channels.md is stale: run python scripts/make_channel_table.py"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_stay_in_the_repository(page):
    text = page.read_text()
    for ref in re.findall(r"(?:\.\./)+[\w.-]+(?:/[\w.-]+)*", text):  # every relative path the page names
        target = (page.parent / ref).resolve()
        assert target.is_relative_to(ROOT), f"{page.name}: {ref} points outside the repository"
        assert target.exists(), f"{page.name}: {ref} does not exist in the repository"
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if re.match(r"[a-z]+://", target):
            continue
        assert (page.parent / target).exists(), f"{page.name}: link to {target} does not resolve"


def test_readme_is_short_and_its_python_example_runs():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    code = re.search(r"```python\n(.*?)```", readme, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    block = scope["block"]
    assert block.n == 25600
    assert block.record.torque == pytest.approx(79.1)
