"""The channel registry: every channel a run produces, with its unit, where it is published and
where it is shown. Every sink, the bag view, the sweep features and the documentation's channel
table derive from it, so adding a channel means adding one entry here and computing it in the
physics or the sensor model.

A channel has

* ``name`` - the key in a block (per-pair channels are patterns: ``pair{i}_stiffness``);
* ``unit`` - SI (REP-103);
* ``source`` - ``physics`` (the stepper), ``sensor`` (the virtual transducers, ``core.sensors``)
  or ``bookkeeping`` (angles, phase and cycle counts the sinks use for timing and labels);
* ``topic`` - the geardyn_msgs/SignalBlock topic (relative to the node's namespace) that carries
  it, or None (not published sample by sample);
* ``view`` - the Rerun time-series panel (``signals/<view>``), or None;
* ``description`` - one line for the documentation;
* ``feature`` - summarised (mean, RMS, mesh harmonics) in a sweep's index;
* ``dataset`` - kept sample by sample in a sweep run's ``.npz``.

Frames: vector channels are in the model frame (x along the line of action from the pinion base
circle towards the gear's, y towards the pinion centre; see docs/model.md).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "CHANNELS",
    "Channel",
    "by_source",
    "channel",
    "register",
    "topic_groups",
    "unit_of",
    "unregister",
    "view_groups",
]

Source = Literal["physics", "sensor", "bookkeeping"]


@dataclass(frozen=True)
class Channel:
    name: str
    unit: str
    source: Source
    description: str
    topic: str | None = None
    view: str | None = None
    feature: bool = True
    dataset: bool = False

    @property
    def per_pair(self) -> bool:
        return "{i}" in self.name

    def matches(self, key: str) -> bool:
        if not self.per_pair:
            return key == self.name
        return re.fullmatch(re.escape(self.name).replace(r"\{i\}", r"\d+"), key) is not None


_DATASET = {  # kept sample by sample in a sweep run's .npz (with what a TSA needs)
    "dte", "pinion_x", "pinion_y", "gear_x", "gear_y", "pinion_bearing_fx", "pinion_bearing_fy",
    "gear_bearing_fx", "gear_bearing_fy", "mesh_normal_force", "mesh_friction_force", "mesh_stiffness", "ste",
    "pinion_x_probe", "pinion_y_probe", "gear_x_probe", "gear_y_probe", "housing_acceleration",
    "pinion_bearing_acceleration", "gear_bearing_acceleration",
    "pinion_rotation_angle", "gear_rotation_angle", "mesh_cycle",
}  # fmt: skip


def _c(name, unit, source, description, topic=None, view=None, feature=True) -> Channel:
    feature = feature and source != "bookkeeping" and "{i}" not in name
    return Channel(name, unit, source, description, topic, view, feature, name in _DATASET)


P, S, B = "physics", "sensor", "bookkeeping"
# fmt: off
_DEFAULT = (
    # physics: the model's response, in the model frame (core.stepper)
    _c("pinion_x", "m", P, "pinion centre displacement along the LOA", "probes", "probes"),
    _c("pinion_y", "m", P, "pinion centre displacement off the LOA (towards the pinion centre)",
       "probes", "probes"),
    _c("gear_x", "m", P, "gear centre displacement along the LOA", "probes", "probes"),
    _c("gear_y", "m", P, "gear centre displacement off the LOA", "probes", "probes"),
    _c("pinion_bearing_fx", "N", P, "pinion bearing force on the shaft, along the LOA (Eq. 18)",
       "bearing_forces", "bearing_forces"),
    _c("pinion_bearing_fy", "N", P, "pinion bearing force on the shaft, off the LOA",
       "bearing_forces", "bearing_forces"),
    _c("gear_bearing_fx", "N", P, "gear bearing force on the shaft, along the LOA",
       "bearing_forces", "bearing_forces"),
    _c("gear_bearing_fy", "N", P, "gear bearing force on the shaft, off the LOA",
       "bearing_forces", "bearing_forces"),
    _c("dte", "m", P, "dynamic transmission error along the LOA (Eq. 17)", "mesh", "dte"),
    _c("mesh_normal_force", "N", P, "total normal (elastic + damping) mesh force", "mesh", "mesh_forces"),
    _c("mesh_friction_force", "N", P, "total sliding-friction force, off the LOA", "mesh", "mesh_forces"),
    _c("mesh_back_force", "N", P, "total normal force on the coast flanks (back-side contact through the "
       "backlash)", "mesh", "mesh_forces"),
    _c("contact_state", "1", P, "+1 drive flanks in contact, 0 teeth separated, -1 coast flanks in contact",
       "mesh", "contact_state"),
    _c("mesh_stiffness", "N/m", P, "mesh stiffness in force (sum over the pairs)", None, "mesh_stiffness"),
    _c("pair{i}_stiffness", "N/m", P, "stiffness of the pair in slot i", None, "mesh_stiffness"),
    _c("pair{i}_normal_load", "N", P, "normal load of the pair in slot i", None, "pair_normal_loads"),
    _c("pair{i}_friction_force", "N", P, "friction force of the pair in slot i",
       None, "pair_friction_forces"),
    _c("mu_in_force", "1", P, "load-weighted friction coefficient in force", None, "mu_in_force"),
    _c("ste", "m", P, "static transmission error at the operating torque", None, None),
    _c("dte_velocity", "m/s", P, "rate of the DTE", None, None),
    _c("pinion_x_velocity", "m/s", P, "pinion centre velocity along the LOA", None, None),
    _c("pinion_y_velocity", "m/s", P, "pinion centre velocity off the LOA", None, None),
    _c("gear_x_velocity", "m/s", P, "gear centre velocity along the LOA", None, None),
    _c("gear_y_velocity", "m/s", P, "gear centre velocity off the LOA", None, None),
    _c("pinion_angle", "rad", P, "vibratory pinion rotation about the nominal", None, None),
    _c("gear_angle", "rad", P, "vibratory gear rotation about the nominal", None, None),
    _c("pinion_speed", "rad/s", P, "vibratory pinion speed about the nominal", None, None),
    _c("gear_speed", "rad/s", P, "vibratory gear speed about the nominal", None, None),
    # sensors: what the rig's transducers read (core.sensors)
    _c("pinion_tach", "V", S, "pinion tachometer TTL waveform", "tach", None, feature=False),
    _c("gear_tach", "V", S, "gear tachometer TTL waveform", "tach", None, feature=False),
    _c("pinion_x_probe", "V", S, "proximity probe at the pinion, x: gap voltage",
       "sensors/probes", "sensor_probes"),
    _c("pinion_y_probe", "V", S, "proximity probe at the pinion, y", "sensors/probes", "sensor_probes"),
    _c("gear_x_probe", "V", S, "proximity probe at the gear, x", "sensors/probes", "sensor_probes"),
    _c("gear_y_probe", "V", S, "proximity probe at the gear, y", "sensors/probes", "sensor_probes"),
    _c("housing_acceleration", "m/s^2", S, "housing accelerometer: bearing forces through structural modes",
       "sensors/accelerometer", "housing_acceleration"),
    _c("pinion_bearing_acceleration", "m/s^2", S, "accelerometer on the pinion bearing housing (radial)",
       "sensors/accelerometer/pinion_bearing", "bearing_accelerations"),
    _c("gear_bearing_acceleration", "m/s^2", S, "accelerometer on the gear bearing housing (radial)",
       "sensors/accelerometer/gear_bearing", "bearing_accelerations"),
    # bookkeeping: the sinks' timing and labels
    _c("pinion_rotation_angle", "rad", B, "total pinion shaft angle (nominal + vibratory)", None, None),
    _c("gear_rotation_angle", "rad", B, "total gear shaft angle", None, None),
    _c("mesh_phase", "1", B, "position in the mesh cycle, 0 to 1", None, None),
    _c("mesh_cycle", "1", B, "mesh cycles completed since the start of the run", None, None),
)
# fmt: on

CHANNELS: dict[str, Channel] = {c.name: c for c in _DEFAULT}


def register(ch: Channel) -> Channel:
    """Add (or replace) a channel: every sink picks it up from the next block on."""
    CHANNELS[ch.name] = ch
    return ch


def unregister(name: str) -> None:
    CHANNELS.pop(name, None)


def channel(key: str) -> Channel:
    """The registry entry of a block key (per-pair keys match their pattern); KeyError if none."""
    ch = CHANNELS.get(key)
    if ch is not None:
        return ch
    for ch in CHANNELS.values():
        if ch.per_pair and ch.matches(key):
            return ch
    raise KeyError(f"no channel {key!r} in the registry (geardyn_ros.core.channels)")


def unit_of(key: str) -> str:
    """SI unit of a channel."""
    return channel(key).unit


def by_source(*sources: Source) -> tuple[str, ...]:
    """Names (patterns for per-pair channels) of the channels of the given sources, in order."""
    return tuple(c.name for c in CHANNELS.values() if c.source in sources)


def _groups(attr: str, keys) -> dict[str, tuple[str, ...]]:
    out: dict[str, list[str]] = {}
    entries = [c for c in CHANNELS.values() if getattr(c, attr)]
    for c in entries:
        out.setdefault(getattr(c, attr), [])
    if keys is None:
        for c in entries:
            if not c.per_pair:
                out[getattr(c, attr)].append(c.name)
    else:
        for c in entries:  # registry order, each pattern expanded over the keys present
            names = [k for k in keys if c.matches(k)] if c.per_pair else [c.name] if c.name in keys else []
            out[getattr(c, attr)] += sorted(names, key=_pair_order)
    return {g: tuple(v) for g, v in out.items() if v}


def _pair_order(key: str):
    m = re.search(r"\d+", key)
    return int(m.group()) if m else 0


def topic_groups(keys=None) -> dict[str, tuple[str, ...]]:
    """SignalBlock topic -> its channels (those among ``keys`` if given), in registry order."""
    return _groups("topic", keys)


def view_groups(keys=None) -> dict[str, tuple[str, ...]]:
    """Rerun panel -> its channels (those among ``keys`` if given; per-pair patterns expanded)."""
    return _groups("view", keys)
