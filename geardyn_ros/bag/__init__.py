"""MCAP bags in the rosbag2 layout: writing, reading, checking and repairing (no rclpy here).

Replay through a ROS graph lives in :mod:`geardyn_ros.ros.replay`.
"""

from .reader import Bag, BagError, BagInfo, repair, scan_file
from .schema import message_definition, type_hash
from .writer import BagWriter, QosSpec, ThreadedBagWriter

__all__ = [
    "Bag",
    "BagError",
    "BagInfo",
    "BagWriter",
    "QosSpec",
    "ThreadedBagWriter",
    "message_definition",
    "repair",
    "scan_file",
    "type_hash",
]
