"""The condition-monitoring metrics library (geardyn_ros.cm) on signals with known answers."""

import math

import numpy as np
import pytest

from geardyn_ros import cm

Z = 28  # teeth
N = 1024  # points per revolution


def revolution(orders: dict[int, float]) -> np.ndarray:
    """One revolution: sum of cosines of the given shaft orders and amplitudes."""
    a = 2 * np.pi * np.arange(N) / N
    return sum(amp * np.cos(k * a) for k, amp in orders.items())


def test_tsa_of_a_synchronous_signal_with_noise_is_the_signal():
    rng = np.random.default_rng(0)
    fs, f_shaft, revs = 20000.0, 25.0, 200
    t = np.arange(int(revs / f_shaft * fs)) / fs
    x = np.cos(2 * np.pi * Z * f_shaft * t) + rng.normal(0.0, 1.0, t.size)
    edges = np.arange(revs + 1) / f_shaft
    avg = cm.tsa(t, x, edges, points=N)
    np.testing.assert_allclose(avg, revolution({Z: 1.0}), atol=0.2)  # noise / sqrt(revs) ~ 0.07
    assert np.std(avg - revolution({Z: 1.0})) < 0.1


def test_regular_residual_and_difference_split_the_orders():
    sig = revolution({1: 0.5, Z: 1.0, Z - 1: 0.2, Z + 1: 0.1, 2 * Z: 0.3, 7: 0.05})
    np.testing.assert_allclose(cm.regular(sig, Z), revolution({1: 0.5, Z: 1.0, Z - 1: 0.2, Z + 1: 0.1, 2 * Z: 0.3}),
                               atol=1e-12)  # fmt: skip
    np.testing.assert_allclose(cm.residual(sig, Z), revolution({Z - 1: 0.2, Z + 1: 0.1, 7: 0.05}), atol=1e-12)
    np.testing.assert_allclose(cm.difference(sig, Z), revolution({7: 0.05}), atol=1e-12)


def test_fm0_of_a_pure_mesh_tone_is_two():
    assert cm.fm0(revolution({Z: 1.3}), Z) == pytest.approx(2.0, rel=1e-9)  # p-p 2A over A
    assert cm.fm0(revolution({Z: 1.0, 2 * Z: 1.0}), Z) == pytest.approx(
        np.ptp(revolution({Z: 1, 2 * Z: 1})) / 2
    )


@pytest.mark.parametrize(
    ("metric", "sine", "gaussian"),
    [(cm.fm4, 1.5, 3.0), (cm.m6a, 2.5, 15.0), (cm.m8a, 35 / 8, 105.0)],
)
def test_moment_metrics_known_values(metric, sine, gaussian):
    """E x^2k / (E x^2)^k: sine (2k-1)!! / (2^k k! / 2^k ...) = 3/2, 5/2, 35/8; Gaussian (2k-1)!!."""
    assert metric(np.sin(2 * np.pi * 5 * np.arange(N) / N)) == pytest.approx(sine, rel=1e-9)
    x = np.random.default_rng(1).normal(size=2_000_000)
    assert metric(x) == pytest.approx(gaussian, rel=0.05)


def test_fm4_of_an_isolated_spike_is_large():
    d = np.zeros(N)
    d[100] = 1.0
    assert cm.fm4(d) == pytest.approx(N * (1 - 1 / N) ** 4 / (1 - 1 / N) ** 2 * 1, rel=0.01)


def test_na4_normalises_by_the_run_variance():
    rng = np.random.default_rng(2)
    d = rng.normal(0.0, 1.0, 100_000)
    assert cm.na4(d, np.var(d)) == pytest.approx(cm.fm4(d), rel=1e-9)  # its own variance: the kurtosis
    assert cm.na4(2 * d, [1.0, 1.0]) == pytest.approx(16 * 3.0, rel=0.05)  # grows with the damage
    assert cm.na4(d, [0.5, 1.5]) == pytest.approx(3.0, rel=0.05)  # the mean of the variances


def test_nb4_of_amplitude_modulated_mesh():
    a = 2 * np.pi * np.arange(N) / N
    steady = np.cos(Z * a)
    burst = (1 + 0.9 * np.exp(-(((a - np.pi) / 0.05) ** 2))) * np.cos(Z * a)
    env = cm.mesh_envelope(steady, Z)
    np.testing.assert_allclose(env, 1.0, atol=1e-9)  # the envelope of a steady mesh tone is its amplitude
    base = np.var(cm.mesh_envelope(revolution({Z: 1.0, Z + 1: 0.05}), Z))
    # a first sideband makes the envelope a sinusoid about its mean: its kurtosis is 1.5
    assert cm.nb4(revolution({Z: 1.0, Z + 1: 0.05}), Z, base) == pytest.approx(1.5, rel=1e-3)
    assert cm.nb4(burst, Z, base) > 100 * 1.5  # a local amplitude change (a damaged tooth) stands out


def test_energy_ratio_and_sidebands():
    sig = revolution({Z: 2.0, 2 * Z: 0.5, Z - 1: 0.3, Z + 1: 0.1, 11: 0.4})
    regular = np.sqrt((2.0**2 + 0.5**2 + 0.3**2 + 0.1**2) / 2)
    assert cm.energy_ratio(sig, Z) == pytest.approx((0.4 / math.sqrt(2)) / regular, rel=1e-9)
    assert cm.sideband_index(sig, Z) == pytest.approx(0.2, rel=1e-9)
    assert cm.sideband_level_factor(sig, Z) == pytest.approx(0.4 / np.std(sig), rel=1e-9)


def test_spectral_kurtosis_known_values():
    fs = 20000.0
    rng = np.random.default_rng(3)
    noise = rng.normal(size=400_000)
    f, sk = cm.spectral_kurtosis(noise, fs, 128)
    assert np.abs(np.median(sk[5:-5])) < 0.05  # Gaussian: 0
    t = np.arange(400_000) / fs
    f, sk = cm.spectral_kurtosis(np.cos(2 * np.pi * 2500.0 * t), fs, 128)
    assert sk[np.argmin(np.abs(f - 2500.0))] == pytest.approx(-1.0, abs=0.02)  # a pure tone: -1


def impulses(fs=50000.0, seconds=2.0, rate=97.0, resonance=8000.0, noise=0.3, seed=4):
    """Decaying 8 kHz bursts at ``rate`` Hz, amplitude modulated at 7 Hz, in noise and a strong tone."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * fs)) / fs
    x = np.zeros(t.size)
    kernel_t = np.arange(int(0.004 * fs)) / fs
    kernel = np.exp(-kernel_t * 2 * np.pi * resonance * 0.03) * np.sin(2 * np.pi * resonance * kernel_t)
    for t0 in np.arange(0.01, seconds - 0.01, 1 / rate):
        i = int(t0 * fs)
        x[i : i + kernel.size] += (1 + 0.5 * np.cos(2 * np.pi * 7.0 * t0)) * kernel[: x.size - i]
    return t, x + rng.normal(0.0, noise, t.size) + 3.0 * np.sin(2 * np.pi * 1200.0 * t)


def test_kurtogram_finds_the_impulsive_band_and_the_envelope_its_rate():
    fs = 50000.0
    _, x = impulses(fs)
    lo, hi, sk = cm.kurtogram_band(x, fs)
    assert sk > 1.0
    assert lo < 8000.0 < hi  # the resonance the impulses ring, not the strong 1.2 kHz tone
    f, amp = cm.envelope_spectrum(x, fs, (lo, hi))

    def peak(freq):
        return amp[np.abs(f - freq) < 1.5].max()

    floor = np.median(amp[(f > 20) & (f < 1000)])
    for k in (1, 2, 3):
        assert peak(97.0 * k) > 10 * floor
    assert peak(97.0 + 7.0) > 3 * floor  # the modulation's sidebands
    assert peak(97.0 - 7.0) > 3 * floor
    # without a band (picked by the kurtogram) the same
    f2, amp2 = cm.envelope_spectrum(x, fs)
    assert amp2[np.abs(f2 - 97.0) < 1.5].max() > 10 * floor


def test_envelope_spectrum_of_an_am_tone_is_the_modulation():
    fs = 20000.0
    t = np.arange(200_000) / fs
    x = (1 + 0.4 * np.cos(2 * np.pi * 50.0 * t)) * np.cos(2 * np.pi * 4000.0 * t)
    f, amp = cm.envelope_spectrum(x, fs, (3000.0, 5000.0))
    assert f[np.argmax(amp)] == pytest.approx(50.0, abs=0.2)
    assert amp.max() == pytest.approx(0.4, rel=0.02)


def test_bad_band_is_refused():
    with pytest.raises(ValueError, match="band"):
        cm.envelope_spectrum(np.zeros(1000), 1000.0, (100.0, 600.0))
