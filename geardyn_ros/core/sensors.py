"""Virtual transducers between the model and the sinks: proximity probes, a housing
accelerometer, tachometer edge jitter (numpy and scipy; the per-sample loops compiled with numba).

Each takes the clean channels of a block (which stay available unchanged) and gives what the
instrument would read:

* probe ``<shaft>_<axis>_probe`` [V] = -sensitivity * gap, gap = gap_m - displacement +
  runout(shaft angle); the runout of the target collar is the sum of its mechanical and
  electrical harmonics (an apparent gap, in m); then the driver's 2nd-order Butterworth
  low-pass (``bandwidth_hz``), white noise (``noise_rms_v``, after the filter: electronics),
  and the ADC (``adc_bits`` over ``adc_min_v`` ... ``adc_max_v``, rounded and clipped);
* accelerometers ``housing_acceleration``, ``pinion_bearing_acceleration`` and
  ``gear_bearing_acceleration`` [m/s^2]: the bearing forces through each one's structural modes,
  H_m(s) = s^2 sum_i g_mi F_i / (s^2 + 2 zeta_m w_m s + w_m^2), discretised with a
  first-order hold, then its low-pass (2nd-order Butterworth), white noise and ADC;
* tachometers ``<shaft>_tach`` [V]: a TTL waveform, pulse k starting when the shaft's rotation
  angle passes 2 pi k / pulses_per_rev and high (5 V) for ``duty`` of each pulse period, and the
  rising-edge times, each moved by Gaussian jitter (``jitter_s`` rms).

Filter states carry across blocks, and start in the steady state of the first sample, so
block boundaries leave no trace and a run has no start transient of its own. Noise is
seeded: the generator of a block is keyed by (seed, first sample index, stream), so the same
seed gives the same data for the same block partition, and a different seed changes the
noise only.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import signal

from ._sensor_kernels import modal_response, sos_cascade, tach_edges
from .block import Block
from .config import SensorsSpec

__all__ = ["PROBES", "TTL_HIGH_V", "SensorSuite", "tach_signals"]

PROBES = ("pinion_x", "pinion_y", "gear_x", "gear_y")
TTL_HIGH_V = 5.0
_FORCES = ("pinion_bearing_fx", "pinion_bearing_fy", "gear_bearing_fx", "gear_bearing_fy")
_INPUTS = (*PROBES, "pinion_rotation_angle", "gear_rotation_angle", *_FORCES)  # the channels read
_STREAM_ACCEL, _STREAM_TACH = 100, 200


class SensorSuite:
    """The transducers of one run (state across blocks)."""

    def __init__(self, spec: SensorsSpec, sample_rate: float, seed: int = 0, *, tach_pulses_per_rev: int = 1,
                 tach_duty: float = 0.1) -> None:  # fmt: skip
        self.spec = spec
        self.fs = float(sample_rate)
        self.seed = int(seed)
        self.tach_pulses_per_rev = int(tach_pulses_per_rev)
        self.tach_duty = float(tach_duty)
        self._sos = _lowpass(spec.probes.bandwidth_hz, self.fs)
        self._accels = {name: _Accelerometer(a, self.fs) for name, a in spec.accelerometers().items()}
        self.reset()

    def reset(self) -> None:
        self._probe_zi: np.ndarray | None = None  # (sections, probes, 2)
        self._tach_last: dict[str, tuple[float, float]] = {}  # shaft -> last pulse phase, its time [s]
        for a in self._accels.values():
            a.reset()

    def state(self) -> tuple:
        """The transducers' state (filters, tachometer phases), to go back to with :meth:`restore`."""
        return (_copied(self._probe_zi), dict(self._tach_last), [a.state() for a in self._accels.values()])

    def restore(self, state: tuple) -> None:
        probe_zi, tach_last, accels = state
        self._probe_zi = _copied(probe_zi)
        self._tach_last = dict(tach_last)
        for a, st in zip(self._accels.values(), accels, strict=True):
            a.restore(st)

    def warm(self, block: Block) -> None:
        """Load the compiled loops now (on ``block``, with a suite of the same spec: this one's state
        is untouched), not in the first real-time block."""
        suite = SensorSuite(self.spec, self.fs, tach_pulses_per_rev=self.tach_pulses_per_rev,
                            tach_duty=self.tach_duty)  # fmt: skip
        suite.process(block, 0)
        suite.tach(block, 0)

    def _rng(self, k0: int, stream: int) -> np.random.Generator:
        return np.random.default_rng([self.seed, int(k0), stream])

    def _noise(self, k0: int, stream: int, sd: float, n: int, chunks: list[int] | None = None) -> np.ndarray:
        """``n`` samples of white noise (rms ``sd``) from sample ``k0`` on: each of ``chunks`` (sizes
        adding to n; default one) from the generator keyed by its own first sample, so the blocks
        of a run get the same noise computed one by one or together."""
        if not chunks or len(chunks) == 1:
            return self._rng(k0, stream).normal(0.0, sd, n)
        starts = k0 + np.concatenate([[0], np.cumsum(chunks[:-1])])
        parts = [self._rng(k, stream).normal(0.0, sd, m) for k, m in zip(starts, chunks, strict=True)]
        return np.concatenate(parts)

    def sense(self, blocks: list[Block], k0: int) -> list[tuple[dict, dict]]:
        """Consecutive ``blocks`` (the first's first sample ``k0``) in one pass: per block its
        tachometer waveforms and sensor channels, and its tachometers' edges, as ``tach`` and
        ``process`` give them block by block (to rounding; noise and jitter the same)."""
        if len(blocks) == 1:
            waves, edges = self.tach(blocks[0], k0)
            return [({**waves, **self.process(blocks[0], k0)}, edges)]
        sizes = [b.n for b in blocks]
        inputs = {name: np.concatenate([b[name] for b in blocks]) for name in _INPUTS}
        joined = Block(t0=blocks[0].t0, sample_rate=blocks[0].sample_rate, channels=inputs)
        waves, found = self._tachometers(joined)
        channels = {**waves, **self.process(joined, k0, chunks=sizes)}
        out, a = [], 0
        for m in sizes:
            part = {name: v[a : a + m] for name, v in channels.items()}
            edges = {shaft: self.jitter(t[(at >= a) & (at < a + m)], k0 + a, j)
                     for j, (shaft, (t, at)) in enumerate(found.items())}  # fmt: skip
            out.append((part, edges))
            a += m
        return out

    def runout(self, shaft_angle: np.ndarray) -> np.ndarray:
        """Apparent gap added by the collar's mechanical and electrical runout [m]."""
        p = self.spec.probes
        r = np.zeros_like(shaft_angle)
        for h in (*p.mechanical_runout, *p.electrical_runout):
            r += h.amplitude_m * np.cos(h.order * shaft_angle + h.phase_rad)
        return r

    def process(self, block: Block, k0: int, *, chunks: list[int] | None = None) -> dict[str, np.ndarray]:
        """The sensor channels of ``block``, whose first sample has index ``k0`` in the run
        (``chunks``: the sizes of the blocks it joins, whose noise it draws as each's own)."""
        p = self.spec.probes
        out: dict[str, np.ndarray] = {}
        gap = p.gap_m - np.stack([block[name] for name in PROBES])  # (probes, n) [m]
        if p.mechanical_runout or p.electrical_runout:
            for i, name in enumerate(PROBES):
                gap[i] += self.runout(block[f"{name.split('_')[0]}_rotation_angle"])
        volts = -p.sensitivity_v_per_m * gap
        if self._sos is not None:  # the four probes' drivers
            if self._probe_zi is None:
                self._probe_zi = signal.sosfilt_zi(self._sos)[None, :, :] * volts[:, :1, None]
            sos_cascade(self._sos, volts, self._probe_zi)
        for i, name in enumerate(PROBES):
            v = volts[i]
            if p.noise_rms_v > 0:
                v = v + self._noise(k0, i, p.noise_rms_v, v.size, chunks)
            out[f"{name}_probe"] = _adc(v, p.adc_bits, p.adc_min_v, p.adc_max_v)
        forces = np.stack([block[f] for f in _FORCES])
        for i, (name, acc) in enumerate(self._accels.items()):
            noise = functools.partial(self._noise, k0, _STREAM_ACCEL + i, chunks=chunks)
            out[f"{name}_acceleration"] = acc.process(forces, noise)
        return out

    def jitter(self, edge_times: np.ndarray, k0: int, shaft: int) -> np.ndarray:
        """Tachometer edge times [s] with the configured jitter (sorted)."""
        sd = self.spec.tach.jitter_s
        if sd <= 0 or edge_times.size == 0:
            return edge_times
        return np.sort(edge_times + self._rng(k0, _STREAM_TACH + shaft).normal(0.0, sd, edge_times.size))

    def tach(self, block: Block, k0: int) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """The tachometers of ``block`` (first sample ``k0``): TTL waveform channels and each
        shaft's rising-edge times [s of run time], jitter applied."""
        waves, found = self._tachometers(block)
        return waves, {shaft: self.jitter(t, k0, i) for i, (shaft, (t, _)) in enumerate(found.items())}

    def _tachometers(self, block: Block) -> tuple[dict[str, np.ndarray], dict[str, tuple]]:
        """The tachometer waveforms of ``block`` and each shaft's (rising-edge times [s], the samples
        at which they were seen), no jitter."""
        return _tach(block, self.tach_pulses_per_rev, self.tach_duty, self._tach_last)


def _lowpass(bandwidth_hz: float, fs: float) -> np.ndarray | None:
    """A 2nd-order Butterworth low-pass at ``bandwidth_hz`` (None: 0, or at or above Nyquist)."""
    return signal.butter(2, bandwidth_hz, fs=fs, output="sos") if 0 < bandwidth_hz < 0.5 * fs else None


def _adc(v: np.ndarray, bits: int, lo: float, hi: float) -> np.ndarray:
    """``v`` rounded to a ``bits``-bit converter over ``lo`` ... ``hi`` and clipped (0 bits: as is)."""
    if not bits:
        return v
    lsb = (hi - lo) / 2**bits
    return np.clip(np.round((v - lo) / lsb) * lsb + lo, lo, hi)


class _Accelerometer:
    """One accelerometer: its transfer path (structural modes), low-pass, noise and ADC."""

    def __init__(self, spec, fs: float) -> None:
        self.spec = spec
        sections, gains = [], []
        for m in spec.modes:  # each mode one second-order section
            w = 2 * np.pi * m.frequency_hz
            tf = ([1.0, 0.0, 0.0], [1.0, 2 * m.damping_ratio * w, w * w])
            b, a, _ = signal.cont2discrete(tf, 1 / fs, method="foh")
            b, a = np.ravel(b) / a[0], np.ravel(a) / a[0]
            sections.append([*b, *a])
            gains.append([m.gain_pinion_fx, m.gain_pinion_fy, m.gain_gear_fx, m.gain_gear_fy])
        self._modes = np.array(sections, dtype=float).reshape(-1, 6)  # (modes, 6)
        self._gains = np.array(gains, dtype=float).reshape(-1, 4)  # (modes, forces)
        # the state of each mode per unit constant force (scipy's, for a steady start)
        self._unit_zi = np.array([signal.lfilter_zi(sec[:3], sec[3:]) for sec in self._modes]).reshape(-1, 2)
        self._sos = _lowpass(spec.bandwidth_hz, fs)
        self.reset()

    def reset(self) -> None:
        self._mode_zi: np.ndarray | None = None  # (modes, 2)
        self._lp_zi: np.ndarray | None = None  # (1, sections, 2)

    def state(self) -> tuple:
        """The filter states (structural modes, low-pass), to go back to with :meth:`restore`."""
        return _copied(self._mode_zi), _copied(self._lp_zi)

    def restore(self, state: tuple) -> None:
        self._mode_zi, self._lp_zi = map(_copied, state)

    def process(self, forces: np.ndarray, noise) -> np.ndarray:
        """Acceleration [m/s^2] from the bearing forces (4, n); ``noise(sd, n)`` gives the noise (drawn
        only when there is noise: a generator costs ~25 us)."""
        if self._mode_zi is None:  # the steady state of the first (constant) force: no acceleration
            self._mode_zi = self._unit_zi * (self._gains @ forces[:, 0])[:, None]
        acc = np.empty((1, forces.shape[1]))
        modal_response(self._gains, np.ascontiguousarray(forces), self._modes, self._mode_zi, acc[0])
        if self._sos is not None:
            if self._lp_zi is None:
                self._lp_zi = signal.sosfilt_zi(self._sos)[None] * acc[0, 0]
            sos_cascade(self._sos, acc, self._lp_zi)
        acc = acc[0]
        spec = self.spec
        if spec.noise_rms_m_per_s2 > 0:
            acc = acc + noise(spec.noise_rms_m_per_s2, acc.size)
        r = spec.range_m_per_s2
        return _adc(acc, spec.adc_bits, -r, r)


def tach_signals(block: Block, pulses_per_rev: int, duty: float, last: dict[str, tuple[float, float]]):
    """TTL waveform channels and rising-edge times [s] of both shafts' tachometers (no jitter).

    A shaft's pulse k starts when its rotation angle passes 2 pi k / pulses_per_rev, the crossing
    interpolated between samples (between blocks too); the signal is high (5 V) for ``duty`` of
    each pulse period. ``last`` carries each shaft's pulse phase and time at the last sample
    across blocks (updated in place).
    """
    waves, edges = _tach(block, pulses_per_rev, duty, last)
    return waves, {shaft: t for shaft, (t, _) in edges.items()}


def _tach(block: Block, pulses_per_rev: int, duty: float, last: dict) -> tuple[dict, dict]:
    """``tach_signals``, each shaft's edges as (times, the samples at which they were seen)."""
    waves: dict[str, np.ndarray] = {}
    edges: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for shaft in ("pinion", "gear"):
        angle = np.ascontiguousarray(block[f"{shaft}_rotation_angle"], dtype=float)
        waves[f"{shaft}_tach"] = wave = np.empty(angle.size)
        phase, t_last = last.get(shaft, (math.nan, math.nan))
        times, seen, phase, t_last = tach_edges(angle, float(block.t0), float(block.sample_rate),
                                                float(pulses_per_rev), float(duty), TTL_HIGH_V, phase, t_last,
                                                wave)  # fmt: skip
        edges[shaft] = (times, seen)
        last[shaft] = (phase, t_last)
    return waves, edges


def _copied(zi: np.ndarray | None) -> np.ndarray | None:
    return None if zi is None else zi.copy()
