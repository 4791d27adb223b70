"""Steady-state spectra and mesh-harmonic amplitudes of model outputs."""

from __future__ import annotations

import math

import numpy as np

from .block import Block, unit_of
from .mesh_stiffness import CycleTable, MeshStiffnessModel

__all__ = [
    "amplitude_spectrum",
    "channel_summary",
    "mesh_harmonics",
    "ste_harmonics",
    "ste_harmonics_vs_torque",
]


def mesh_harmonics(x: np.ndarray, sample_rate: float, mesh_frequency: float, orders: int = 5) -> np.ndarray:
    """Amplitudes (same unit as x) of the mesh orders 1..orders, by least squares.

    The mean and all orders are fitted jointly, so the record need not hold a whole number
    of mesh cycles (leakage-free for a periodic steady state). ``x`` (samples,) gives
    (orders,); several channels side by side, (samples, channels), give (orders, channels).
    """
    x = np.asarray(x, dtype=float)
    t = np.arange(x.shape[0]) / sample_rate
    if orders * mesh_frequency >= sample_rate / 2:
        raise ValueError(
            f"mesh order {orders} at {orders * mesh_frequency:.6g} Hz is above the Nyquist frequency "
            f"{sample_rate / 2:.6g} Hz; raise the sample rate"
        )
    w = 2 * math.pi * mesh_frequency * np.arange(1, orders + 1)
    basis = np.column_stack([np.ones_like(t), np.cos(np.outer(t, w)), np.sin(np.outer(t, w))])
    coef, *_ = np.linalg.lstsq(basis, x, rcond=None)
    return np.hypot(coef[1 : orders + 1], coef[orders + 1 :])


def amplitude_spectrum(x: np.ndarray, sample_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Single-sided amplitude spectrum (Hann window, amplitude-corrected): (f [Hz], |X|)."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    win = np.hanning(x.size)
    spec = np.abs(np.fft.rfft(x * win)) * 2.0 / win.sum()
    return np.fft.rfftfreq(x.size, 1.0 / sample_rate), spec


def channel_summary(block: Block, mesh_frequency: float, channels, orders: int = 5) -> dict[str, dict]:
    """mean, RMS of the alternating part and mesh harmonics of each channel."""
    channels = list(channels)
    x = np.column_stack([block[name] for name in channels])  # one least-squares fit for all of them
    harmonics = mesh_harmonics(x, block.sample_rate, mesh_frequency, orders)
    means, rms = np.mean(x, axis=0), np.std(x, axis=0)
    return {name: {"unit": unit_of(name), "mean": float(means[i]), "rms": float(rms[i]),
                   "harmonics": [float(a) for a in harmonics[:, i]]}
            for i, name in enumerate(channels)}  # fmt: skip


def ste_harmonics(table: CycleTable, orders: int = 5, points: int = 1024) -> np.ndarray:
    """Amplitudes [m] of the static transmission error at mesh orders 1..orders."""
    _, ste = table.uniform(points)
    spec = np.fft.rfft(ste) / points * 2.0
    return np.abs(spec[1 : orders + 1])


def ste_harmonics_vs_torque(stiffness: MeshStiffnessModel, torques, orders: int = 5) -> np.ndarray:
    """STE harmonic amplitudes [m], shape (len(torques), orders), for pinion torques [N m] (Fig. 10)."""
    return np.array([ste_harmonics(stiffness.cycle_table(float(T)), orders) for T in torques])
