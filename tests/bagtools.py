"""Helpers for the bag tests: decode a bag's messages with rclpy's own deserialiser."""

from __future__ import annotations

from rclpy.serialization import deserialize_message

from geardyn_ros.bag import Bag
from geardyn_ros.ros.outputs import message_class


def decoded(paths, *, allow_damaged=False, exclude=(), zero_rtf=True) -> dict[str, list]:
    """topic -> decoded messages in log-time order (the real-time factor in GearboxState,
    which depends on the machine, is zeroed unless ``zero_rtf`` is false)."""
    out: dict[str, list] = {}
    classes: dict[str, type] = {}
    for m in Bag(paths, allow_damaged=allow_damaged).messages():
        if m.topic in exclude:
            continue
        cls = classes.setdefault(m.type_name, message_class(m.type_name))
        msg = deserialize_message(m.data, cls)
        if zero_rtf and m.type_name == "geardyn_msgs/msg/GearboxState":
            msg.real_time_factor = 0.0
        out.setdefault(m.topic, []).append(msg)
    return out


def log_times(paths, topic=None) -> list[int]:
    return [m.log_time_ns for m in Bag(paths).messages(None if topic is None else [topic])]
