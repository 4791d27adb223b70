"""The physics core: configuration, geometry, mesh stiffness, friction, LTV models, stepper,
virtual sensors and the channel registry.

Pure numerics (numpy, scipy, and numba for the stepper's compiled inner loops); it never
imports ROS, MCAP or Rerun. Typical use::

    from geardyn_ros.core import GearSystem, OperatingCondition, Stepper, load_example

    system = GearSystem.from_config(load_example("example_ii_b"))
    stepper = Stepper(system, OperatingCondition(speed=510.5, torque=56.49, oil_temp_c=60.0))
    block = stepper.advance(512)          # 10 ms at 51.2 kHz
    block["dte"], block["pinion_bearing_fy"]
"""

from .analysis import (
    amplitude_spectrum,
    channel_summary,
    mesh_harmonics,
    ste_harmonics,
    ste_harmonics_vs_torque,
)
from .block import Block, BlockRecord, concatenate
from .channels import CHANNELS, Channel
from .config import EXAMPLES, ConfigError, GearboxConfig
from .geometry import GearPairGeometry, GeometryError
from .loading import load_config, load_example, parse_config
from .mesh_stiffness import CycleTable, MeshStiffnessModel, StiffnessTableError
from .model import GearSystem, LTVModel, OperatingCondition, eq21_frequencies
from .sensors import SensorSuite
from .stepper import DiscreteCycle, DivergenceError, Stepper

__all__ = [
    "CHANNELS",
    "EXAMPLES",
    "Block",
    "BlockRecord",
    "Channel",
    "ConfigError",
    "CycleTable",
    "DiscreteCycle",
    "DivergenceError",
    "GearPairGeometry",
    "GearSystem",
    "GearboxConfig",
    "GeometryError",
    "LTVModel",
    "MeshStiffnessModel",
    "OperatingCondition",
    "SensorSuite",
    "Stepper",
    "StiffnessTableError",
    "amplitude_spectrum",
    "channel_summary",
    "concatenate",
    "eq21_frequencies",
    "load_config",
    "load_example",
    "mesh_harmonics",
    "parse_config",
    "ste_harmonics",
    "ste_harmonics_vs_torque",
]
