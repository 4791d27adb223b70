"""Run settings: one validated object holds every setting of a run and the only bounds on them.

The node's parameters, ``geardyn simulate``'s flags and a sweep's ``run:`` section all become a
:class:`RunSettings`; an out-of-range value is refused with the field, the value and what is
allowed.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import AfterValidator, Field, ValidationError, model_validator

from ..core.config import Frozen, bounded, format_errors
from ..core.stepper import SAMPLE_RATE_RANGE_HZ

__all__ = ["RunSettings", "SettingsError"]


class SettingsError(ValueError):
    """A run setting is out of its allowed range."""


def _open_unit(value: float) -> float:
    if not 0.0 < value < 1.0:
        raise ValueError(f"{value!r} is not allowed; allowed: 0 < duty < 1")
    return value


# The standard-type topics' default rate: one message per default block. At 1 kHz they were 30 of the
# node's 40 messages a block and most of its messaging cost; the full-rate signals are on the
# SignalBlock topics, and a consumer that wants them faster sets decimated_rate (up to sample_rate).
DECIMATED_RATE_HZ = 100.0


class RunSettings(Frozen):
    """How a run is sampled and cut into blocks, and what its sensors emit.

    sample_rate [Hz] - output rate of every channel; block_duration [s] - the length of one
    block (the unit of publication, recording and of operating-point changes); decimated_rate
    [Hz] - the rate of the standard-type topics (JointState, WrenchStamped); the tachometers'
    pulses per revolution and duty; seed - the sensors' noise (same seed, same data); model -
    ``mdof`` (6 DOF) or ``sdof``; initial - ``steady`` (periodic steady state), ``static`` or
    ``rest``.
    """

    sample_rate: bounded(*SAMPLE_RATE_RANGE_HZ, "Hz") = 51200.0
    block_duration: bounded(1e-4, 10.0, "s") = 0.01
    decimated_rate: bounded(1e-3, SAMPLE_RATE_RANGE_HZ[1], "Hz") = DECIMATED_RATE_HZ
    tach_pulses_per_rev: Annotated[int, Field(ge=1, le=1000)] = 1
    tach_duty: Annotated[float, AfterValidator(_open_unit)] = 0.1
    seed: Annotated[int, Field(ge=0, lt=2**63)] = 0
    model: Literal["mdof", "sdof"] = "mdof"
    initial: Literal["steady", "static", "rest"] = "steady"

    @model_validator(mode="after")
    def _rates(self) -> RunSettings:
        if self.decimated_rate > self.sample_rate:
            raise ValueError(f"decimated_rate = {self.decimated_rate!r} Hz is not allowed; allowed: "
                             f"0 < decimated_rate <= sample_rate ({self.sample_rate!r} Hz)")  # fmt: skip
        return self

    @classmethod
    def make(cls, *, origin: str = "run settings", **values) -> RunSettings:
        """Validated settings; SettingsError naming every bad field otherwise."""
        try:
            return cls.model_validate(values)
        except ValidationError as err:
            raise SettingsError(format_errors(err, origin, what="run settings")) from None

    @property
    def block_samples(self) -> int:
        """Samples per block."""
        return max(1, round(self.block_duration * self.sample_rate))

    @property
    def block_seconds(self) -> float:
        """Exact block length [s] (whole samples)."""
        return self.block_samples / self.sample_rate
