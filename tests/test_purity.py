"""The physics core, the engine and the bag package stay pure: importing them, and running the
engine, pulls in no ROS or Rerun module (and the core and engine no MCAP either)."""

import subprocess
import sys

import pytest

RUN = (
    "import sys, geardyn_ros.core as c, geardyn_ros.engine as e; "
    "system = c.GearSystem.from_config(c.load_example('example_ii_b')); "
    "e.simulate(system, c.OperatingCondition(speed=500.0, torque=50.0), duration=0.001); "
)


@pytest.mark.parametrize(
    ("code", "banned"),
    [
        (RUN, ("rclpy", "rerun", "mcap", "rosbags", "geardyn_msgs")),
        ("import geardyn_ros.bag, geardyn_ros.sweep.spec; ", ("rclpy", "rerun", "rosbags", "geardyn_msgs")),
    ],
)
def test_no_io_frameworks(code, banned):
    check = f"bad = [m for m in sys.modules if m.split('.')[0] in {banned!r}]; print(','.join(bad))"
    out = subprocess.run([sys.executable, "-c", "import sys; " + code + check], capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert out.stdout.strip() == ""


def _imports(path):
    """The geardyn_ros modules a module imports (relative imports resolved), at any depth."""
    import ast

    pkg = path.parent
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = pkg
            for _ in range(node.level - 1):
                base = base.parent
            target = base / (node.module or "").replace(".", "/") if node.module else base
            names = [target] if node.module else [base / a.name for a in node.names]
            out |= {t for t in names if t.with_suffix(".py").exists() or (t / "__init__.py").exists()}
    return out


def test_core_has_no_import_cycle():
    """The modules of geardyn_ros.core import each other in one direction only (config and
    geometry used to import each other)."""
    from pathlib import Path

    core = Path(__file__).resolve().parents[1] / "geardyn_ros" / "core"
    graph = {p.with_suffix(""): {t for t in _imports(p) if t.parent == core and t.name != "__init__"}
             for p in core.glob("*.py") if p.name != "__init__.py"}  # fmt: skip
    seen, done = set(), set()

    def visit(node, trail):
        assert node not in trail, "import cycle: " + " -> ".join(p.name for p in [*trail, node])
        if node in done:
            return
        for nxt in graph.get(node, ()):
            visit(nxt, [*trail, node])
        done.add(node)

    for node in graph:
        visit(node, [])
    seen |= done
    assert len(seen) == len(graph) >= 15
