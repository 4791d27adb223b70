"""Standard condition-monitoring metrics on recorded signals (numpy/scipy only), with the
definitions practitioners use, so a faulty run can be scored as a CM algorithm would score it.

Gears (on the time-synchronous average of one shaft, ``tsa``; Lebold, McClintic, Campbell, Byington
& Maynard, "Review of vibration analysis methods for gearbox diagnostics and prognostics", 2000):

* ``tsa``: time-synchronous average over shaft revolutions, angle-resampled between the
  keyphasor (tach) edges (McFadden 1987).
* ``regular``: the regular meshing signal: the shaft orders 1 and 2 and each mesh harmonic with
  its first-order sidebands. ``residual``: the TSA without the shaft orders 1 and 2 and the mesh
  harmonics; ``difference``: the TSA without the whole regular meshing signal (Stewart 1977).
* ``fm0`` = peak-to-peak of the TSA / sum of the mesh-harmonic amplitudes (Stewart 1977).
* ``fm4`` = N sum d^4 / (sum d^2)^2 of the difference signal d (3 for Gaussian noise; an isolated
  tooth fault makes it peaky); ``m6a`` = N^2 sum d^6 / (sum d^2)^3 and ``m8a`` = N^3 sum d^8 /
  (sum d^2)^4, more sensitive to peaks (Martin 1989).
* ``na4`` = the kurtosis of a residual normalised by the mean variance of the residuals of the
  run so far (or a baseline) instead of its own (Zakrajsek, Townsend & Decker 1993), so it keeps
  growing with the damage; ``nb4`` the same of the envelope of the TSA band-passed around the
  mesh frequency (``mesh_envelope``; Zakrajsek 1994).
* ``energy_ratio`` = rms of the difference signal / rms of the regular meshing signal
  (Swansson 1980); ``sideband_index`` = the mean amplitude of the first sidebands of a mesh
  harmonic; ``sideband_level_factor`` = their sum / rms of the TSA.

Bearings (on the raw acceleration; Randall & Antoni, "Rolling element bearing diagnostics - a
tutorial", MSSP 25, 2011):

* ``spectral_kurtosis`` = <|X(t, f)|^4> / <|X(t, f)|^2>^2 - 2 over a short-time Fourier transform
  (Antoni 2006: 0 for Gaussian noise, -1 for a pure tone, large in bands of repetitive
  impulses); ``kurtogram_band`` the band of highest spectral kurtosis over window lengths.
* ``envelope`` / ``envelope_spectrum``: band-pass (a band picked by spectral kurtosis), Hilbert
  envelope, its amplitude spectrum: the bearing's defect frequencies and their sidebands (on a
  run-up: order-track the envelope, ``order_track``, and take its ``order_spectrum``).

Angle domain:

* ``order_track``: computed order tracking — the signal resampled at equal shaft angles, the
  angle interpolated (monotonic cubic) through the tach edges (Fyfe & Munck 1997), so a run-up
  becomes a stationary signal in shaft orders; ``order_spectrum`` its amplitude spectrum in
  orders; ``order_map`` spectra of successive groups of revolutions against their speed (an
  order line is vertical, a resonance a curve of falling order as the speed rises).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "difference", "energy_ratio", "envelope", "envelope_spectrum", "fm0", "fm4", "kurtogram_band", "m6a",
    "m8a", "mesh_envelope", "na4", "nb4", "order_map", "order_spectrum", "order_track", "regular", "residual",
    "revolutions", "sideband_index", "sideband_level_factor", "spectral_kurtosis", "tsa",
]  # fmt: skip


def revolutions(t: np.ndarray, x: np.ndarray, edges: np.ndarray, points: int = 512) -> np.ndarray:
    """(revolutions, points): x resampled at ``points`` equal angles of each whole revolution
    between the tach edges (one edge per revolution) inside the record, the angle a monotonic
    cubic through the edges (so equal angles stay equal angles while the shaft accelerates)."""
    tracked = order_track(t, x, edges, points)
    return tracked.reshape(-1, points)


def tsa(t: np.ndarray, x: np.ndarray, edges: np.ndarray, points: int = 512) -> np.ndarray:
    """Time-synchronous average of x over the revolutions between tach edges (angle-resampled)."""
    return revolutions(t, x, edges, points).mean(axis=0)


def _orders(avg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    spec = np.fft.rfft(np.asarray(avg, dtype=float), axis=-1)
    return spec, np.arange(spec.shape[-1])


def _meshing(orders: np.ndarray, teeth: int, sidebands: int) -> np.ndarray:
    """The orders of the regular meshing signal: the mean, shaft orders 1 and 2, and the mesh
    harmonics k * teeth +- 0 ... ``sidebands``."""
    regular = orders <= 2
    for k in range(1, orders[-1] // teeth + 1):
        regular |= np.abs(orders - k * teeth) <= sidebands
    return regular


def regular(avg: np.ndarray, teeth: int, sidebands: int = 1) -> np.ndarray:
    """The regular meshing signal of a TSA (one revolution): shaft orders 1-2 and the mesh harmonics
    with ``sidebands`` orders of sidebands (mean removed)."""
    spec, orders = _orders(avg)
    keep = _meshing(orders, teeth, sidebands)
    keep[0] = False
    return np.fft.irfft(np.where(keep, spec, 0.0), n=np.shape(avg)[-1], axis=-1)


def residual(avg: np.ndarray, teeth: int, sidebands: int = 0) -> np.ndarray:
    """The TSA (one revolution) without the mean, the shaft orders 1 and 2 and the mesh harmonics
    k * teeth (and their sidebands up to ``sidebands``: 1 gives the difference signal)."""
    spec, orders = _orders(avg)
    spec[..., _meshing(orders, teeth, sidebands)] = 0.0
    return np.fft.irfft(spec, n=np.shape(avg)[-1], axis=-1)


def difference(avg: np.ndarray, teeth: int) -> np.ndarray:
    """The difference signal: the TSA without its regular meshing signal (first sidebands included)."""
    return residual(avg, teeth, sidebands=1)


def _amplitudes(avg: np.ndarray) -> np.ndarray:
    """Amplitude of each shaft order in a TSA of one revolution."""
    avg = np.asarray(avg, dtype=float)
    amp = 2.0 * np.abs(np.fft.rfft(avg)) / avg.size
    amp[0] /= 2.0
    return amp


def fm0(avg: np.ndarray, teeth: int) -> float:
    """Peak-to-peak of the TSA over the sum of its mesh-harmonic amplitudes."""
    amp = _amplitudes(avg)
    harmonics = amp[teeth::teeth]
    return float(np.ptp(avg) / harmonics.sum())


def _moment_ratio(d: np.ndarray, power: int) -> float:
    d = np.asarray(d, dtype=float) - np.mean(d)
    return float(np.mean(d**power) / np.mean(d**2) ** (power // 2))


def fm4(d: np.ndarray) -> float:
    """Normalised kurtosis N sum (d - mean)^4 / (sum (d - mean)^2)^2 of a residual or difference signal."""
    return _moment_ratio(d, 4)


def m6a(d: np.ndarray) -> float:
    """N^2 sum (d - mean)^6 / (sum (d - mean)^2)^3 of a difference signal (15 for Gaussian noise)."""
    return _moment_ratio(d, 6)


def m8a(d: np.ndarray) -> float:
    """N^3 sum (d - mean)^8 / (sum (d - mean)^2)^4 of a difference signal (105 for Gaussian noise)."""
    return _moment_ratio(d, 8)


def na4(d: np.ndarray, baseline_variance) -> float:
    """Kurtosis of a residual normalised by the squared mean variance of the run's residuals so far
    (a number, or the variances of each record: their mean is taken)."""
    d = np.asarray(d, dtype=float) - np.mean(d)
    return float(np.mean(d**4) / np.mean(baseline_variance) ** 2)


def mesh_envelope(avg: np.ndarray, teeth: int, half_band: int | None = None) -> np.ndarray:
    """Envelope of a TSA band-passed around its first mesh harmonic (orders teeth +- half_band,
    default teeth // 2): the amplitude of its analytic signal."""
    half_band = teeth // 2 if half_band is None else int(half_band)
    spec, orders = _orders(avg)
    spec = np.where(np.abs(orders - teeth) <= half_band, spec, 0.0)
    n = np.shape(avg)[-1]
    analytic = np.fft.ifft(np.concatenate([spec, np.zeros(n - spec.size)]) * 2.0)
    return np.abs(analytic)


def nb4(avg: np.ndarray, teeth: int, baseline_variance, half_band: int | None = None) -> float:
    """NA4 of the mesh envelope: the envelope's kurtosis normalised by the mean variance of the
    envelopes of the run so far (``mesh_envelope`` of each record)."""
    return na4(mesh_envelope(avg, teeth, half_band), baseline_variance)


def energy_ratio(avg: np.ndarray, teeth: int) -> float:
    """rms of the difference signal over rms of the regular meshing signal."""
    return float(np.std(difference(avg, teeth)) / np.std(regular(avg, teeth)))


def sideband_index(avg: np.ndarray, teeth: int, harmonic: int = 1) -> float:
    """Mean amplitude of the first-order sidebands of mesh harmonic ``harmonic``."""
    amp = _amplitudes(avg)
    k = harmonic * teeth
    return float(0.5 * (amp[k - 1] + amp[k + 1]))


def sideband_level_factor(avg: np.ndarray, teeth: int) -> float:
    """Sum of the first mesh harmonic's first-order sidebands over the rms of the TSA."""
    return float(2 * sideband_index(avg, teeth) / np.std(avg))


def spectral_kurtosis(x: np.ndarray, fs: float, nperseg: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies [Hz], SK) of x over a short-time Fourier transform (Hann, 75 % overlap)."""
    from scipy import signal

    f, _, Z = signal.stft(np.asarray(x, dtype=float) - np.mean(x), fs=fs, nperseg=nperseg,
                          noverlap=3 * nperseg // 4, boundary=None, padded=False)  # fmt: skip
    p = np.abs(Z) ** 2
    m2 = p.mean(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sk = np.where(m2 > 0, (p**2).mean(axis=-1) / m2**2 - 2.0, 0.0)
    return f, sk


def kurtogram_band(x: np.ndarray, fs: float, windows=(16, 32, 64, 128, 256, 512),
                   min_frequency: float = 0.0) -> tuple[float, float, float]:  # fmt: skip
    """(low, high [Hz], SK): the band of highest spectral kurtosis over the STFT window lengths
    ``windows`` (a short-time-Fourier kurtogram; the band is the window's bandwidth, 2 fs / N
    wide, around the frequency of the peak), above ``min_frequency``."""
    best = (0.0, 0.0, -np.inf)
    for n in windows:
        f, sk = spectral_kurtosis(x, fs, n)
        half = fs / n
        ok = (f - half > max(min_frequency, 0.0)) & (f + half < 0.5 * fs)
        if not ok.any():
            continue
        i = np.flatnonzero(ok)[np.argmax(sk[ok])]
        if sk[i] > best[2]:
            best = (float(f[i] - half), float(f[i] + half), float(sk[i]))
    if not np.isfinite(best[2]):
        raise ValueError(f"no STFT window of {windows} fits a band in the record of {np.size(x)} samples")
    return best


def envelope(x: np.ndarray, fs: float, band: tuple[float, float] | None = None, *,
             squared: bool = False) -> np.ndarray:  # fmt: skip
    """The Hilbert envelope (or its square) of x band-passed to ``band`` [Hz] (4th-order Butterworth,
    zero phase; None: the band of ``kurtogram_band``); order-track it for a run-up."""
    from scipy import signal

    x = np.asarray(x, dtype=float)
    if band is None:
        band = kurtogram_band(x, fs)[:2]
    lo, hi = band
    if not 0 < lo < hi < 0.5 * fs:
        raise ValueError(f"band = {band!r} Hz must lie inside 0 ... {0.5 * fs:g} Hz (low < high)")
    sos = signal.butter(4, [lo, hi], btype="bandpass", fs=fs, output="sos")
    env = np.abs(signal.hilbert(signal.sosfiltfilt(sos, x - x.mean())))
    return env**2 if squared else env


def envelope_spectrum(x: np.ndarray, fs: float, band: tuple[float, float] | None = None, *,
                      squared: bool = False) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """(frequencies [Hz], amplitude) of the envelope of x band-passed to ``band`` [Hz] (4th-order
    Butterworth, zero phase; None: picked by ``kurtogram_band``): the Hilbert envelope (or its
    square), mean removed, Hann window, amplitude-corrected."""
    env = envelope(x, fs, band, squared=squared)
    env = env - env.mean()
    w = np.hanning(env.size)
    return np.fft.rfftfreq(env.size, 1.0 / fs), 2.0 * np.abs(np.fft.rfft(env * w)) / w.sum()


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
