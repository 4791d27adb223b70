"""A ROS user's workspace (issue 13): colcon (colcon-core + colcon-ros from PyPI) builds
msg_defs/geardyn_msgs and the Python package (msg_defs/geardyn_ros) against the ROS 2 wheels,
and the node starts from the install space — in an environment of its own that has the wheels
but not this checkout's editable install, so it can only be the workspace's packages."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from geardyn_ros.bag import Bag

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

ROOT = Path(__file__).resolve().parents[1]
# what the node needs at run time (the rest of the dependencies serve other commands)
NODE_DEPS = ("numpy", "scipy", "pydantic", "PyYAML", "numba", "mcap", "zstandard", "lz4", "ros-")


def _requirements() -> list[str]:
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    runtime = [d for d in meta["project"]["dependencies"] if d.startswith(NODE_DEPS)]
    build = [d for d in meta["build-system"]["requires"] if not d.startswith("scikit-build")]
    return ["colcon-core>=0.15,<1", "colcon-ros>=0.4,<1", *runtime, *build]


@pytest.mark.slow
def test_colcon_builds_the_workspace_and_the_node_runs_from_the_install_space(tmp_path):
    if shutil.which("cmake") is None:
        pytest.fail("cmake is needed to build msg_defs/geardyn_msgs")
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    # no byte-compiling of the wheels' 30 000 files: a quarter of the install's time, and Python
    # compiles what the node imports when it first imports it
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-compile", *_requirements()], check=True)
    src = tmp_path / "ws" / "src" / "geardyn_ros"
    files = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                           check=True, capture_output=True).stdout.decode().split("\0")  # fmt: skip
    for f in filter(None, files):
        if (ROOT / f).is_file():
            (src / f).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / f, src / f)
    env = {"PATH": f"{venv / 'bin'}:/usr/bin:/bin", "HOME": str(tmp_path)}
    ws = tmp_path / "ws"
    build = subprocess.run(["colcon", "build", "--cmake-args", f"-DGEARDYN_ROS_PREFIX={venv}",
                            f"-DPython3_EXECUTABLE={py}"], cwd=ws, env=env, capture_output=True, text=True)  # fmt: skip
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert "Finished <<< geardyn_msgs" in build.stdout
    assert "Finished <<< geardyn_ros" in build.stdout
    # an ordinary ament_cmake package: its C type support built and installed
    assert list((ws / "install" / "geardyn_msgs").rglob("libgeardyn_msgs__rosidl_typesupport_c.so"))
    bag = tmp_path / "run.mcap"
    script = (
        ". install/setup.sh && "
        "python -c 'import geardyn_ros, geardyn_msgs; print(geardyn_ros.__file__); print(geardyn_msgs.__file__)' && "
        f"install/geardyn_ros/lib/geardyn_ros/geardyn node --ros-args -p time_mode:=sim -p max_duration:=0.2 "
        f"-p record:={bag} -p example:=example_i"
    )
    env["ROS_DOMAIN_ID"] = str(60 + os.getpid() % 40)
    res = subprocess.run(["bash", "-c", script], cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    where = res.stdout.splitlines()[:2]
    assert where[0].startswith(str(ws / "install" / "geardyn_ros"))
    assert where[1].startswith(str(ws / "install" / "geardyn_msgs"))
    info = Bag(bag).info()
    assert info.topics["/gearbox/state"].count == 20
    assert info.topics["/gearbox/probes"].count == 20
    assert info.geardyn()["source"] == "node"
