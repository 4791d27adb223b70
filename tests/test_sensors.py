"""Virtual transducers (issue 7, sensors): probes, housing accelerometer, tach jitter, seeds."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from geardyn_ros.core import ConfigError, SensorSuite, parse_config
from geardyn_ros.core.block import Block
from geardyn_ros.core.config import SensorsSpec
from geardyn_ros.core.loading import load_example
from geardyn_ros.core.sensors import PROBES

FS = 51200.0


def spec(**probes) -> SensorsSpec:
    data = {"probes": probes} if probes else {}
    return SensorsSpec.model_validate(data)


def synthetic(n=5120, t0=0.0, *, x=None, forces=None, speed=500.0):
    """A block with given probe displacements [m] and bearing forces [N]."""
    t = t0 + np.arange(n) / FS
    ch = {
        p: (x[p](t) if x and p in x else 1e-7 * np.sin(2 * np.pi * 2275 * t + i))
        for i, p in enumerate(PROBES)
    }
    ch["pinion_rotation_angle"] = speed * t
    ch["gear_rotation_angle"] = speed * t * 25 / 31
    for f in ("pinion_bearing_fx", "pinion_bearing_fy", "gear_bearing_fx", "gear_bearing_fy"):
        ch[f] = forces[f](t) if forces and f in forces else np.full(n, 1350.0)
    return Block(t0=t0, sample_rate=FS, channels=ch)


def test_ideal_probe_is_gap_times_sensitivity():
    b = synthetic()
    clean = {k: v.copy() for k, v in b.channels.items()}
    out = SensorSuite(spec(), FS).process(b, 0)
    for p in PROBES:
        np.testing.assert_allclose(out[f"{p}_probe"], -7874.0 * (1.27e-3 - b[p]), rtol=1e-12)
    assert out["pinion_x_probe"].mean() == pytest.approx(-10.0, abs=1e-3)  # 1.27 mm at 7.874 V/mm
    for k, v in clean.items():  # the clean channels are untouched
        assert np.array_equal(b[k], v)


def test_runout_follows_the_shaft_angle():
    s = spec(mechanical_runout=[{"order": 1, "amplitude_m": 5e-6, "phase_rad": 0.3}],
             electrical_runout=[{"order": 2, "amplitude_m": 2e-6}])  # fmt: skip
    b = synthetic()
    ideal = SensorSuite(spec(), FS).process(b, 0)
    out = SensorSuite(s, FS).process(b, 0)
    for p in PROBES:
        theta = b[f"{p.split('_')[0]}_rotation_angle"]
        runout = 5e-6 * np.cos(theta + 0.3) + 2e-6 * np.cos(2 * theta)
        np.testing.assert_allclose(out[f"{p}_probe"] - ideal[f"{p}_probe"], -7874.0 * runout, atol=1e-12)


def test_noise_and_adc_as_specified():
    b = synthetic(n=51200)
    ideal = SensorSuite(spec(), FS).process(b, 0)
    noisy = SensorSuite(spec(noise_rms_v=0.01), FS, seed=3).process(b, 0)
    for p in PROBES:
        assert np.std(noisy[f"{p}_probe"] - ideal[f"{p}_probe"]) == pytest.approx(0.01, rel=0.03)
    q = SensorSuite(spec(adc_bits=12, adc_min_v=-12.0, adc_max_v=-8.0), FS).process(b, 0)
    lsb = 4.0 / 2**12
    codes = (q["pinion_x_probe"] + 12.0) / lsb
    assert np.allclose(codes, np.round(codes), atol=1e-6)
    assert np.abs(q["pinion_x_probe"] - ideal["pinion_x_probe"]).max() <= lsb / 2 + 1e-12
    clipped = SensorSuite(spec(adc_bits=12, adc_min_v=-9.0, adc_max_v=-8.0), FS).process(b, 0)
    assert clipped["pinion_x_probe"].min() == -9.0  # -10 V is below the range: clipped


def test_bandwidth_is_the_minus_3_db_point_and_blocks_leave_no_trace():
    f_c = 5000.0
    x = {p: (lambda t: 1e-6 * np.sin(2 * np.pi * f_c * t)) for p in PROBES}
    s = spec(bandwidth_hz=f_c)
    whole = SensorSuite(s, FS).process(synthetic(n=10240, x=x), 0)["pinion_x_probe"]
    suite = SensorSuite(s, FS)
    parts = [suite.process(synthetic(n=5120, t0=k * 0.1, x=x), k * 5120)["pinion_x_probe"] for k in range(2)]
    np.testing.assert_allclose(np.concatenate(parts), whole, rtol=0, atol=1e-12)
    tail = whole[-4096:] - whole[-4096:].mean()
    gain = (np.ptp(tail) / 2) / (7874.0 * 1e-6)
    assert gain == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_accelerometer_transfer_path():
    mode = {"frequency_hz": 2000.0, "damping_ratio": 0.05, "gain_pinion_fy": 0.02}
    s = SensorsSpec.model_validate({"accelerometer": {"modes": [mode]}})
    steady = SensorSuite(s, FS).process(synthetic(), 0)["housing_acceleration"]
    assert np.abs(steady).max() < 1e-9  # static bearing forces do not accelerate the housing
    F = 100.0
    forces = {"pinion_bearing_fy": lambda t: 1350.0 + F * np.sin(2 * np.pi * 2000.0 * t)}
    a = SensorSuite(s, FS).process(synthetic(n=51200, forces=forces), 0)["housing_acceleration"]
    amp = np.ptp(a[-8192:]) / 2
    assert amp == pytest.approx(0.02 * F / (2 * 0.05), rel=0.02)  # |H(j w_n)| = g / (2 zeta)


def test_bearing_accelerometers_have_their_own_paths_bandwidth_and_adc():
    """Each accelerometer has its own transfer path from each bearing force (the pinion bearing's sees
    the pinion's force through its own modes), and its own low-pass, noise and ADC."""
    F = 100.0
    forces = {"pinion_bearing_fx": lambda t: 1350.0 + F * np.sin(2 * np.pi * 2600.0 * t)}
    out = SensorSuite(spec(), FS).process(synthetic(n=51200, forces=forces), 0)
    amp = {k: np.ptp(out[f"{k}_acceleration"][-8192:]) / 2 for k in ("housing", "pinion_bearing", "gear_bearing")}
    # at the pinion-bearing housing's 2.6 kHz mode (gain 0.02, zeta 0.04): g / (2 zeta j), plus the
    # 11.5 kHz mode's quasi-static part -(2.6 / 11.5)^2 g (gain 0.03)
    assert amp["pinion_bearing"] == pytest.approx(F * abs(0.02 / 0.08j - (2.6 / 11.5) ** 2 * 0.03), rel=0.03)
    assert amp["gear_bearing"] < 0.2 * amp["pinion_bearing"]  # the gear bearing's cross path is weak
    lowpass = {"pinion_bearing_accelerometer": {"bandwidth_hz": 2000.0, "adc_bits": 8, "range_m_per_s2": 100.0}}
    cut = SensorSuite(SensorsSpec.model_validate(lowpass), FS).process(synthetic(n=51200, forces=forces), 0)
    a = cut["pinion_bearing_acceleration"]
    assert np.ptp(a[-8192:]) / 2 < 0.7 * amp["pinion_bearing"]  # 2nd-order low-pass: -4.5 dB at 2.6 kHz
    assert np.ptp(a[-8192:]) / 2 > 0.45 * amp["pinion_bearing"]
    lsb = 200.0 / 2**8
    np.testing.assert_allclose(a / lsb, np.round(a / lsb), atol=1e-9)  # on the ADC's grid
    assert np.abs(a).max() <= 100.0


def test_accelerometer_spec_is_checked():
    with pytest.raises(ValidationError, match="bandwidth_hz"):
        SensorsSpec.model_validate({"gear_bearing_accelerometer": {"bandwidth_hz": -1.0}})
    with pytest.raises(ValidationError, match="range_m_per_s2"):
        SensorsSpec.model_validate({"pinion_bearing_accelerometer": {"range_m_per_s2": 0.0}})


def test_seeds():
    b = synthetic()
    noisy = {"noise_rms_m_per_s2": 0.5}
    s = SensorsSpec.model_validate({"probes": {"noise_rms_v": 0.01}, "accelerometer": noisy,
                                    "pinion_bearing_accelerometer": noisy, "gear_bearing_accelerometer": noisy,
                                    "tach": {"jitter_s": 1e-5}})  # fmt: skip
    one, same, other = (SensorSuite(s, FS, seed=k).process(b, 0) for k in (1, 1, 2))
    ideal = SensorSuite(spec(), FS).process(b, 0)
    for c in one:
        assert np.array_equal(one[c], same[c])
        assert not np.array_equal(one[c], other[c])
    for p in PROBES:  # different noise, same physics
        d = other[f"{p}_probe"] - one[f"{p}_probe"]
        assert np.std(d) == pytest.approx(0.01 * math.sqrt(2), rel=0.1)
        assert abs(np.mean(one[f"{p}_probe"] - ideal[f"{p}_probe"])) < 5e-4
    edges = np.arange(200) * 1e-3
    j1, j1b, j2 = (SensorSuite(s, FS, seed=k).jitter(edges, 0, 0) for k in (1, 1, 2))
    assert np.array_equal(j1, j1b)
    assert not np.array_equal(j1, j2)
    assert np.std(j1 - edges) == pytest.approx(1e-5, rel=0.15)


def test_sensor_config_errors_name_the_field():
    data = load_example("example_ii_b").model_dump(mode="json")
    data["sensors"] = {"probes": {"sensitivity_v_per_m": 7.874}}
    with pytest.raises(ConfigError, match=r"sensors\.probes\.sensitivity_v_per_m.*V/mm"):
        parse_config(data)
    data["sensors"] = {"probes": {"adc_min_v": 1.0, "adc_max_v": 0.0}}
    with pytest.raises(ConfigError, match="adc_max_v"):
        parse_config(data)
    data["sensors"] = {"tach": {"jitter_s": 10.0}}
    with pytest.raises(ConfigError, match=r"sensors\.tach\.jitter_s"):
        parse_config(data)


def test_same_seed_same_bag(tmp_path, capsys):
    """Through the whole offline path: the sensor topics are seeded; the clean ones do not move."""
    import yaml
    from bagtools import decoded

    from geardyn_ros.cli import main

    data = load_example("example_ii_b").model_dump(mode="json")
    data["sensors"] = {"probes": {"noise_rms_v": 0.005, "bandwidth_hz": 10000.0, "adc_bits": 16,
                                  "mechanical_runout": [{"order": 1, "amplitude_m": 3e-6}]},
                       "accelerometer": {"noise_rms_m_per_s2": 0.2}, "tach": {"jitter_s": 2e-6}}  # fmt: skip
    cfg = tmp_path / "rig.yaml"
    cfg.write_text(yaml.safe_dump(data))
    runs = {}
    for name, seed in (("a", 1), ("b", 1), ("c", 2)):
        out = tmp_path / f"{name}.mcap"
        assert main(["simulate", "--config", str(cfg), "--duration", "0.05", "--seed", str(seed), "--out", str(out),
                     "--json"]) == 0  # fmt: skip
        runs[name] = decoded(out)
    capsys.readouterr()
    assert runs["a"] == runs["b"]
    for topic in ("/gearbox/sensors/probes", "/gearbox/sensors/accelerometer", "/gearbox/tach/pinion_pulses"):
        assert runs["a"][topic] != runs["c"][topic], topic
    for topic in ("/gearbox/probes", "/gearbox/mesh", "/gearbox/bearing_forces"):
        assert runs["a"][topic] == runs["c"][topic], topic
    probe = np.asarray(runs["a"]["/gearbox/sensors/probes"][0].samples)
    assert -10.1 < probe.mean() < -9.9


def test_compiled_filters_are_scipys_recurrences():
    """The transducers' compiled loops give scipy's filters: the probe drivers' sections bit for bit
    (the same recurrence), an accelerometer's modes the sum of scipy's lfilter of each mode's force
    (to rounding), with the states carried across calls as scipy carries them."""
    from scipy import signal

    from geardyn_ros.core._sensor_kernels import modal_response, sos_cascade

    rng = np.random.default_rng(1)
    x = rng.normal(size=(4, 1024))
    sos = signal.butter(4, 3000.0, fs=FS, output="sos")
    zi0 = rng.normal(size=(4, sos.shape[0], 2))
    want, want_zi = signal.sosfilt(sos, x, axis=-1, zi=np.moveaxis(zi0, 0, 1))
    got, zi = x.copy(), zi0.copy()
    sos_cascade(sos, got[:, :512], zi)
    sos_cascade(sos, got[:, 512:], zi)
    assert np.array_equal(got, want)
    assert np.array_equal(np.moveaxis(zi, 0, 1), want_zi)

    forces = rng.normal(size=(4, 1024))
    gains = rng.normal(size=(3, 4))
    modes = []
    for f_hz, zeta in ((2000.0, 0.05), (6500.0, 0.02), (11000.0, 0.08)):
        w = 2 * np.pi * f_hz
        b, a, _ = signal.cont2discrete(([1.0, 0.0, 0.0], [1.0, 2 * zeta * w, w * w]), 1 / FS, method="foh")
        modes.append((np.ravel(b) / a[0], np.ravel(a) / a[0]))
    want = sum(signal.lfilter(b, a, g @ forces) for (b, a), g in zip(modes, gains, strict=True))
    sections = np.array([[*b, *a] for b, a in modes])
    out, zi = np.empty(1024), np.zeros((3, 2))
    modal_response(gains, forces[:, :300], sections, zi, out[:300])
    modal_response(gains, np.ascontiguousarray(forces[:, 300:]), sections, zi, out[300:])
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-12 * np.abs(want).max())
