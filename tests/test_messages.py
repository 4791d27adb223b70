"""The geardyn_msgs interface package: built and installed by the one `pip install`."""

import re
from pathlib import Path

MSG_DIR = Path(__file__).resolve().parents[1] / "msg_defs" / "geardyn_msgs" / "msg"


def test_messages_import_and_round_trip():
    from geardyn_msgs.msg import GearboxState, SignalBlock, TachPulses
    from rclpy.serialization import deserialize_message, serialize_message

    blk = SignalBlock(sequence=7, sample_rate=51200.0, n_samples=2, channel_names=["dte", "pinion_x"],
                      channel_units=["m", "m"], samples=[1e-6, 2e-6, 3e-7, 4e-7])  # fmt: skip
    blk.header.frame_id = "gearbox_loa"
    back = deserialize_message(serialize_message(blk), SignalBlock)
    assert back.sequence == 7
    assert list(back.samples) == [1e-6, 2e-6, 3e-7, 4e-7]
    assert back.header.frame_id == "gearbox_loa"
    state = GearboxState(pinion_speed=510.5, friction_law="benedict_kelley", pairs_in_contact=[True, False, True])
    assert deserialize_message(serialize_message(state), GearboxState).pairs_in_contact == [True, False, True]
    assert TachPulses(shaft="pinion", pulses_per_revolution=1).shaft == "pinion"


def test_every_field_is_documented():
    """Each field line of every .msg carries a comment (unit, frame or meaning)."""
    for path in MSG_DIR.glob("*.msg"):
        for line in path.read_text().splitlines():
            code = line.split("#", 1)[0].strip()
            if not code or code.startswith("std_msgs/Header"):
                continue
            assert "#" in line, f"{path.name}: undocumented field {code!r}"
            assert re.match(r"^[\w/]+(\[\])? \w+", code), f"{path.name}: {code!r}"
