"""The engine: one block loop for every run, with no ROS, MCAP or Rerun in it.

It takes a gear system, one validated :class:`RunSettings` and an operating-point source, and
yields complete blocks (physics, sensors computed once, and the typed record of what was in
force) to sinks behind one small protocol (``open``, ``write``, ``close``)::

    from geardyn_ros.core import GearSystem, load_example
    from geardyn_ros.engine import Collector, Engine, RunSettings

    system = GearSystem.from_config(load_example("example_ii_b"))
    engine = Engine(system, RunSettings())
    keep = Collector()
    engine.run([keep], samples=5120)
    block = keep.result()          # 0.1 s of every channel, sensors included
"""

from .engine import (
    BATCH_SECONDS,
    ContactTally,
    Engine,
    Pacer,
    RunBlock,
    RunContext,
    RunStatus,
    Sink,
    StatusSink,
    block_count,
    default_build_threads,
)
from .profile import Profile, ProfileError, ProfileSource
from .settings import DECIMATED_RATE_HZ, RunSettings, SettingsError
from .simulate import simulate, speed_sweep
from .sinks import ArraysSink, Collector
from .sources import Constant, OperatingPointSource, Ramp, Schedule, SetPoints

__all__ = [
    "BATCH_SECONDS",
    "DECIMATED_RATE_HZ",
    "ArraysSink",
    "Collector",
    "Constant",
    "ContactTally",
    "Engine",
    "OperatingPointSource",
    "Pacer",
    "Profile",
    "ProfileError",
    "ProfileSource",
    "Ramp",
    "RunBlock",
    "RunContext",
    "RunSettings",
    "RunStatus",
    "Schedule",
    "SetPoints",
    "SettingsError",
    "Sink",
    "StatusSink",
    "block_count",
    "default_build_threads",
    "simulate",
    "speed_sweep",
]
