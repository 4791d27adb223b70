"""Virtual transducers between the model and the sinks: proximity probes, a housing
accelerometer, tachometer edge jitter (numpy/scipy only).

Each takes the clean channels of a block (which stay available unchanged) and gives what the
instrument would read:

* probe ``<shaft>_<axis>_probe`` [V] = -sensitivity * gap, gap = gap_m - displacement +
  runout(shaft angle); the runout of the target collar is the sum of its mechanical and
  electrical harmonics (an apparent gap, in m); then the driver's 2nd-order Butterworth
  low-pass (``bandwidth_hz``), white noise (``noise_rms_v``, after the filter: electronics),
  and the ADC (``adc_bits`` over ``adc_min_v`` ... ``adc_max_v``, rounded and clipped);
* ``housing_acceleration`` [m/s^2]: the bearing forces through a few structural modes,
  H_m(s) = s^2 sum_i g_mi F_i / (s^2 + 2 zeta_m w_m s + w_m^2), discretised with a
  first-order hold, plus white noise;
* tachometer edges: each rising edge moved by Gaussian jitter (``jitter_s`` rms).

Filter states carry across blocks, and start in the steady state of the first sample, so
block boundaries leave no trace and a run has no start transient of its own. Noise is
seeded: the generator of a block is keyed by (seed, first sample index, stream), so the same
seed gives the same data for the same block partition, and a different seed changes the
noise only.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from .block import Block
from .config import SensorsSpec

__all__ = ["PROBES", "SENSOR_CHANNELS", "SensorSuite"]

PROBES = ("pinion_x", "pinion_y", "gear_x", "gear_y")
SENSOR_CHANNELS = (*(f"{p}_probe" for p in PROBES), "housing_acceleration")
_FORCES = ("pinion_bearing_fx", "pinion_bearing_fy", "gear_bearing_fx", "gear_bearing_fy")
_STREAM_ACCEL, _STREAM_TACH = 100, 200


class SensorSuite:
    """The transducers of one run (state across blocks)."""

    def __init__(self, spec: SensorsSpec, sample_rate: float, seed: int = 0) -> None:
        self.spec = spec
        self.fs = float(sample_rate)
        self.seed = int(seed)
        bw = spec.probes.bandwidth_hz
        self._sos = signal.butter(2, bw, fs=self.fs, output="sos") if 0 < bw < 0.5 * self.fs else None
        self._modes = []
        for m in spec.accelerometer.modes:
            w = 2 * np.pi * m.frequency_hz
            tf = ([1.0, 0.0, 0.0], [1.0, 2 * m.damping_ratio * w, w * w])
            b, a, _ = signal.cont2discrete(tf, 1 / self.fs, method="foh")
            gains = np.array([m.gain_pinion_fx, m.gain_pinion_fy, m.gain_gear_fx, m.gain_gear_fy])
            self._modes.append((np.ravel(b), np.ravel(a), gains))
        self.reset()

    def reset(self) -> None:
        self._probe_zi: dict[str, np.ndarray] = {}
        self._mode_zi: list[np.ndarray | None] = [None] * len(self._modes)

    def _rng(self, k0: int, stream: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, int(k0), stream])

    def runout(self, shaft_angle: np.ndarray) -> np.ndarray:
        """Apparent gap added by the collar's mechanical and electrical runout [m]."""
        p = self.spec.probes
        r = np.zeros_like(shaft_angle)
        for h in (*p.mechanical_runout, *p.electrical_runout):
            r += h.amplitude_m * np.cos(h.order * shaft_angle + h.phase_rad)
        return r

    def process(self, block: Block, k0: int) -> dict[str, np.ndarray]:
        """The sensor channels of ``block``, whose first sample has index ``k0`` in the run."""
        p = self.spec.probes
        out: dict[str, np.ndarray] = {}
        for i, name in enumerate(PROBES):
            shaft = name.split("_")[0]
            gap = p.gap_m - block[name] + self.runout(block[f"{shaft}_rotation_angle"])
            v = -p.sensitivity_v_per_m * gap
            if self._sos is not None:
                zi = self._probe_zi.get(name)
                if zi is None:
                    zi = signal.sosfilt_zi(self._sos) * v[0]
                v, self._probe_zi[name] = signal.sosfilt(self._sos, v, zi=zi)
            if p.noise_rms_v > 0:
                v = v + self._rng(k0, i).normal(0.0, p.noise_rms_v, v.size)
            if p.adc_bits:
                lsb = (p.adc_max_v - p.adc_min_v) / 2**p.adc_bits
                v = np.clip(np.round((v - p.adc_min_v) / lsb) * lsb + p.adc_min_v, p.adc_min_v, p.adc_max_v)
            out[f"{name}_probe"] = v
        forces = np.stack([block[f] for f in _FORCES])
        acc = np.zeros(block.n)
        for j, (b, a, gains) in enumerate(self._modes):
            f = gains @ forces
            zi = self._mode_zi[j]
            if zi is None:  # the steady state of a constant force: no acceleration
                zi = signal.lfilter_zi(b, a) * f[0]
            y, self._mode_zi[j] = signal.lfilter(b, a, f, zi=zi)
            acc += y
        noise = self.spec.accelerometer.noise_rms_m_per_s2
        if noise > 0:
            acc = acc + self._rng(k0, _STREAM_ACCEL).normal(0.0, noise, acc.size)
        out["housing_acceleration"] = acc
        return out

    def jitter(self, edge_times: np.ndarray, k0: int, shaft: int) -> np.ndarray:
        """Tachometer edge times [s] with the configured jitter (sorted)."""
        sd = self.spec.tach.jitter_s
        if sd <= 0 or edge_times.size == 0:
            return edge_times
        return np.sort(edge_times + self._rng(k0, _STREAM_TACH + shaft).normal(0.0, sd, edge_times.size))
