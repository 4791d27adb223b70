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
