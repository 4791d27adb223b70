"""Standard gear condition-monitoring metrics on recorded signals (numpy only), so a faulty run
can be scored as a CM algorithm would score it.

* ``tsa``: time-synchronous average over shaft revolutions, angle-resampled between the
  keyphasor (tach) edges (McFadden 1987).
* ``residual``: the TSA with the regular meshing components removed: the shaft orders 1 and 2
  and each mesh harmonic with its first sidebands (Stewart 1977; Lebold et al. 2000).
* ``fm4``: the normalised kurtosis of the residual (3 for Gaussian noise; an isolated tooth
  fault makes it peaky); ``na4`` normalises by the mean residual variance of a baseline set of
  revolutions instead (Zakrajsek et al. 1993), so it keeps growing with the damage.
* ``order_track``: computed order tracking — the signal resampled at equal shaft angles, the
  angle interpolated (monotonic cubic) through the tach edges (Fyfe & Munck 1997), so a run-up
  becomes a stationary signal in shaft orders; ``order_spectrum`` its amplitude spectrum in
  orders; ``order_map`` spectra of successive groups of revolutions against their speed (an
  order line is vertical, a resonance a curve of falling order as the speed rises).
"""

from __future__ import annotations

import numpy as np

__all__ = ["fm4", "na4", "order_map", "order_spectrum", "order_track", "residual", "revolutions", "tsa"]


def revolutions(t: np.ndarray, x: np.ndarray, edges: np.ndarray, points: int = 512) -> np.ndarray:
    """(revolutions, points): x resampled at ``points`` equal angles of each whole revolution
    between the tach edges (one edge per revolution) inside the record, the angle a monotonic
    cubic through the edges (so equal angles stay equal angles while the shaft accelerates)."""
    tracked = order_track(t, x, edges, points)
    return tracked.reshape(-1, points)


def tsa(t: np.ndarray, x: np.ndarray, edges: np.ndarray, points: int = 512) -> np.ndarray:
    """Time-synchronous average of x over the revolutions between tach edges (angle-resampled)."""
    return revolutions(t, x, edges, points).mean(axis=0)


def residual(avg: np.ndarray, teeth: int, sidebands: int = 1) -> np.ndarray:
    """The TSA (one revolution) without its regular meshing components: the mean, shaft orders
    1 and 2, and the mesh harmonics k * teeth +- 0 ... ``sidebands``."""
    spec = np.fft.rfft(np.asarray(avg, dtype=float), axis=-1)
    orders = np.arange(spec.shape[-1])
    regular = orders <= 2
    for k in range(1, orders[-1] // teeth + 1):
        regular |= np.abs(orders - k * teeth) <= sidebands
    spec[..., regular] = 0.0
    return np.fft.irfft(spec, n=np.shape(avg)[-1], axis=-1)


def fm4(d: np.ndarray) -> float:
    """Normalised kurtosis N sum (d - mean)^4 / (sum (d - mean)^2)^2 of a residual or difference signal."""
    d = np.asarray(d, dtype=float) - np.mean(d)
    return float(d.size * np.sum(d**4) / np.sum(d**2) ** 2)


def na4(d: np.ndarray, baseline_variance: float) -> float:
    """Kurtosis of a residual normalised by the squared mean variance of a baseline's residuals."""
    d = np.asarray(d, dtype=float) - np.mean(d)
    return float(np.mean(d**4) / baseline_variance**2)


def order_track(t: np.ndarray, x: np.ndarray, edges: np.ndarray, points: int = 512) -> np.ndarray:
    """x at ``points`` equal angles per revolution over the whole revolutions between the tach
    edges (one per revolution), the angle a monotonic cubic (PCHIP) through the edges: (revs * points,)."""
    from scipy.interpolate import PchipInterpolator

    t, x, edges = (np.asarray(a, dtype=float) for a in (t, x, edges))
    edges = edges[(edges >= t[0]) & (edges <= t[-1])]
    if edges.size < 3:
        raise ValueError(f"order tracking needs at least 3 tach edges in the record ({edges.size})")
    revs = np.arange(edges.size, dtype=float)
    time_at = PchipInterpolator(revs, edges)  # the time of each angle (revolutions)
    angles = np.arange((edges.size - 1) * points) / points
    return np.interp(time_at(angles), t, x)


def order_spectrum(x_angle: np.ndarray, points: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """(orders, amplitude) of an order-tracked signal (Hann window, amplitude-corrected)."""
    x = np.asarray(x_angle, dtype=float) - np.mean(x_angle)
    w = np.hanning(x.size)
    amp = 2.0 * np.abs(np.fft.rfft(x * w)) / w.sum()
    return np.fft.rfftfreq(x.size, d=1.0 / points), amp


def order_map(t: np.ndarray, x: np.ndarray, edges: np.ndarray, *, revs_per_frame: int = 16,
              points: int = 512) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """(orders, speed of each frame [rev/s], amplitude (frames, orders)): order spectra of
    successive groups of ``revs_per_frame`` revolutions, each at its mean shaft speed."""
    edges = np.asarray(edges, dtype=float)
    edges = edges[(edges >= t[0]) & (edges <= t[-1])]
    tracked = order_track(t, x, edges, points)
    frame = revs_per_frame * points
    n = tracked.size // frame
    if n < 1:
        raise ValueError(
            f"an order map needs at least {revs_per_frame} revolutions ({edges.size - 1} recorded)"
        )
    spectra, speeds = [], []
    for i in range(n):
        orders, amp = order_spectrum(tracked[i * frame : (i + 1) * frame], points)
        spectra.append(amp)
        speeds.append(revs_per_frame / (edges[(i + 1) * revs_per_frame] - edges[i * revs_per_frame]))
    return orders, np.array(speeds), np.array(spectra)
