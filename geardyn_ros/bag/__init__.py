"""MCAP bags in the rosbag2 layout: writing, reading, checking and repairing (no rclpy here).

Replay through a ROS graph lives in :mod:`geardyn_ros.ros.replay`.
"""

from .process_writer import ProcessBagWriter
from .reader import Bag, BagError, BagInfo, repair, scan_file
from .schema import message_definition, type_hash
from .writer import BagWriter, QosSpec

__all__ = [
    "Bag",
    "BagError",
    "BagInfo",
    "BagWriter",
    "ProcessBagWriter",
    "QosSpec",
    "message_definition",
    "repair",
    "scan_file",
    "type_hash",
]
