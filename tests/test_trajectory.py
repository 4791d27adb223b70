"""Operating trajectories (issue 14, first part): profiles from files and shortcuts, their
errors, the shaft angle as the integral of the speed, the drive's acceleration carried by the
mesh, the minimum speed, and profiles in `geardyn simulate`."""

import dataclasses
import math

import numpy as np
import pytest
from bagtools import decoded

from geardyn_ros.cli import main
from geardyn_ros.core import GearSystem, OperatingCondition, load_example
from geardyn_ros.core import stepper as stepper_module
from geardyn_ros.core.config import ToothFault
from geardyn_ros.core.stepper import DiscreteCycle, Stepper, check_operating_point
from geardyn_ros.engine import Collector, Engine, Profile, ProfileError, ProfileSource, RunSettings


@pytest.fixture(scope="module")
def ii_b():
    return GearSystem.from_config(load_example("example_ii_b"))


def rpm(x):
    return x * math.pi / 30


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_and_yaml_profiles_read_the_same(tmp_path):
    csv = write(tmp_path, "p.csv", "# run-up then a load step\ntime_s, speed_rpm, torque_n_m\n0, 1000, 50\n"
                "1.0, 3000, 50\n\n1.5, 3000, 80  # step\n")  # fmt: skip
    points = [(0, rpm(1000), 50), (1.0, rpm(3000), 50), (1.5, rpm(3000), 80)]
    yml = write(tmp_path, "p.yaml", "points:\n" + "".join(
        f"  - {{time_s: {t}, speed_rad_per_s: {w!r}, torque_n_m: {m}}}\n" for t, w, m in points))
    a, b = Profile.from_file(csv), Profile.from_file(yml)
    for p in (a, b):
        np.testing.assert_allclose(p.time, [0, 1.0, 1.5])
        np.testing.assert_allclose(p.speed, [rpm(1000), rpm(3000), rpm(3000)], rtol=1e-12)
        np.testing.assert_allclose(p.torque, [50, 50, 80])
    assert a.lines == (3, 4, 6)
    assert b.lines == (2, 3, 4)
    # block means are exact integrals of the piecewise-linear profile
    op = a.block(OperatingCondition(speed=100.0, torque=1.0), 0.9, 1.1)
    assert op.speed == pytest.approx((rpm(2800) + rpm(3000)) / 2 * 0.5 + rpm(3000) * 0.5)
    assert op.acceleration == pytest.approx((rpm(3000) - rpm(2800)) / 0.2)


def test_a_blocks_means_within_a_segment_are_those_across_segments():
    """A block within one linear segment of a profile (a run-up's, mostly) takes its means from the
    values at its ends; they are the general trapezoids' to rounding, at a segment's knots too, and
    a flat segment's acceleration is exactly zero (a standing point, not a family's)."""
    p = Profile(np.array([0.0, 1.0, 2.5, 3.0]), np.array([100.0, 300.0, 300.0, 200.0]),
                np.array([50.0, 60.0, 40.0, 40.0]), np.array([40.0, 60.0, 60.0, 70.0]))  # fmt: skip
    base = OperatingCondition(speed=100.0, torque=1.0)
    for t0 in (*np.random.default_rng(1).uniform(0.0, 3.2, 300), 0.0, 0.99, 1.0, 2.49):
        op, (w0, _), (w1, _) = p.block(base, t0, t0 + 0.01), p.at(t0), p.at(t0 + 0.01)
        assert op.speed == pytest.approx(p.mean(p.speed, t0, t0 + 0.01), rel=1e-15)
        assert op.torque == pytest.approx(p.mean(p.torque, t0, t0 + 0.01), rel=1e-15)
        assert op.oil_temp_c == pytest.approx(p.mean(p.oil_temp_c, t0, t0 + 0.01), rel=1e-15)
        assert op.acceleration == pytest.approx((w1 - w0) / 0.01, rel=1e-12, abs=1e-9)
    assert p.block(base, 1.5, 1.51).acceleration == 0.0


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("time_s,speed_rpm,torque_n_m\n0,1000,50\n0.5,1200,50\n0.4,1300,50\n", "line 4: time_s = 0.4 does not increase"),
        ("time_s,speed_rpm,torque_n_m\n0,1000,50\n0.5,nan,50\n", "line 3: speed = nan is not a finite number"),
        ("time_s,speed_rpm,torque_n_m\n0,1000,50\n0.5,-3,50\n", "line 3: speed = -0.314159 rad/s"),
        ("time_s,speed_rpm,torque_n_m\n0,1000,50\n0.5,1,50\n", "line 3: speed = 0.10472 rad/s (1 rpm) is below"),
        ("time_s,speed_rpm,torque_n_m\n0,1000,-5\n", "line 2: torque_n_m = -5.0; allowed: >= 0"),
        ("time_s,speed_rpm,torque_n_m\n0,fast,5\n", "line 2: speed_rpm = 'fast' is not a number"),
        ("time_s,speed,torque_n_m\n0,100,5\n", "line 1: unknown column(s) speed"),
        ("time_s,speed_rpm,torque_n_m\n0,100\n", "line 2: 2 values for the 3 columns"),
        ("time_s,speed_rpm,torque_n_m,oil_temperature_c\n0,1000,5,300\n", "oil_temperature_c = 300.0"),
        ("time_s,speed_rpm,torque_n_m\n0,5000,1\n0.01,1000,1\n", "line 2: acceleration = -41887.9 rad/s^2"),
    ],
)
def test_bad_profiles_name_file_line_and_value(tmp_path, ii_b, text, fragment):
    path = write(tmp_path, "bad.csv", text)
    def load_and_check():
        Profile.from_file(path).check(ii_b, OperatingCondition.from_config(ii_b.config))

    with pytest.raises(ProfileError) as err:
        load_and_check()
    assert str(err.value).startswith(str(path))
    assert fragment in str(err.value)


def test_minimum_speed_is_a_mesh_frequency_of_one_hertz(ii_b):
    low = ii_b.min_speed
    assert ii_b.geometry.mesh_frequency(low) == pytest.approx(1.0)
    op = OperatingCondition.from_config(ii_b.config, speed=0.5 * low)
    with pytest.raises(ValueError, match="below the model's minimum"):
        check_operating_point(ii_b, op)
    check_operating_point(ii_b, dataclasses.replace(op, speed=low))


def run(system, profile, seconds, **settings):
    s = RunSettings(**settings)
    keep = Collector()
    op = OperatingCondition.from_config(system.config)
    Engine(system, s, ProfileSource(profile, op, block_seconds=s.block_seconds)).run(
        [keep], samples=round(seconds * s.sample_rate))
    return keep.result(), keep


def test_run_up_angle_is_the_integral_of_the_speed(ii_b):
    """The shaft's nominal angle at every block start equals the integral of the profile's speed
    (each block's speed takes effect at its first sample); tach edges and mesh cycles follow it."""
    profile = Profile.ramp(rpm(1000), rpm(3000), 1.0, 56.49)
    block, keep = run(ii_b, profile, 1.0)
    fs, n = block.sample_rate, 512
    nominal = block["pinion_rotation_angle"] - block["pinion_angle"]
    starts = np.arange(0, block.n, n)
    t = starts / fs
    exact = rpm(1000) * t + 0.5 * (rpm(3000) - rpm(1000)) / 1.0 * t**2
    err = np.abs(nominal[starts] - nominal[0] - exact)
    assert err.max() < 1e-9 * exact[-1]
    revs = (nominal[-1] - nominal[0]) / (2 * math.pi)
    edges = keep.tach_edges()["pinion"]
    assert abs(edges.size - revs) <= 1
    # the mesh position (cycle count + phase) is z times the nominal shaft angle, sample by sample,
    # across all 100 operating-point switches (a switch at a cycle's end once counted a cycle twice)
    position = block["mesh_cycle"] + block["mesh_phase"]
    np.testing.assert_allclose(position - position[0], (nominal - nominal[0]) * 28 / (2 * math.pi), atol=1e-9)


def test_the_mesh_carries_the_gear_inertia_of_a_fast_run_up(ii_b):
    """At 2000 rad/s^2 the mesh carries J_g (r_bp/r_bg)^2 alpha more than the load torque: the
    mean normal force rises by that over r_bp, the drive torque by (J_p + J_g') alpha."""
    alpha = 2000.0
    w0 = rpm(3000)
    ramp = Profile.ramp(w0, w0 + alpha * 0.2, 0.2, 56.49)
    still = Profile.ramp(w0 + alpha * 0.1, w0 + alpha * 0.1 + 1e-9, 0.2, 56.49)
    fast, _ = run(ii_b, ramp, 0.2)
    slow, _ = run(ii_b, still, 0.2)
    extra = ii_b.gear_inertia_at_pinion * alpha
    assert fast.record.op.acceleration == pytest.approx(alpha)
    assert fast.record.mesh_torque == pytest.approx(56.49 + extra, rel=1e-9)
    assert fast.record.drive_torque == pytest.approx(56.49 + extra + ii_b.bodies.J_p * alpha, rel=1e-9)
    half, r_bp = fast.n // 2, ii_b.geometry.r_bp
    # the mean normal force is the static load, the gear's inertia included (extra is 1 % of it)
    assert fast["mesh_normal_force"][half:].mean() == pytest.approx((56.49 + extra) / r_bp, rel=5e-4)
    assert slow["mesh_normal_force"][half:].mean() == pytest.approx(56.49 / r_bp, rel=5e-4)


def test_simulate_runs_a_profile_and_the_bag_re_runs(tmp_path, capsys):
    path = write(tmp_path, "p.csv", "time_s,speed_rpm,torque_n_m\n0,2000,40\n0.1,2500,40\n0.15,2500,70\n")
    bag, again = tmp_path / "p.mcap", tmp_path / "again.mcap"
    assert main(["simulate", "--profile", str(path), "--out", str(bag), "--json"]) == 0
    states = decoded(bag)["/gearbox/state"]
    assert len(states) == 15  # the profile's length in 10 ms blocks
    speeds = np.array([s.pinion_speed for s in states])
    np.testing.assert_allclose(speeds[:10], rpm(2000) + (np.arange(10) + 0.5) * 0.01 / 0.1 * rpm(500), rtol=1e-12)
    torques = np.array([s.pinion_torque for s in states])
    assert torques[:10] == pytest.approx([40.0] * 10)
    assert torques[-1] == pytest.approx(70 - 0.5 * 30 * 0.01 / 0.05)
    assert main(["simulate", "--from-bag", str(bag), "--out", str(again), "--json"]) == 0
    assert decoded(again) == decoded(bag)
    assert main(["simulate", "--run-up", "2000:2400:0.05", "--duration", "0.06", "--json"]) == 0
    capsys.readouterr()
    assert main(["simulate", "--run-up", "2000:1000:1"]) == 2
    assert "a run-up goes up in speed" in capsys.readouterr().err
    assert main(["simulate", "--profile", str(path), "--ramp-torque-to", "50", "--out", str(bag)]) == 2
    assert "replace --ramp" in capsys.readouterr().err


def test_sweeps_take_a_profile_as_a_setting_and_as_an_axis(tmp_path, capsys):
    """run.profile (a shortcut or a file beside the spec) and axes over run.* (here the run-up
    time); a run-up below the minimum speed is an invalid point with the reason."""
    import pandas as pd
    import yaml

    (tmp_path / "coast.csv").write_text("time_s,speed_rpm,torque_n_m\n0,3000,50\n0.1,2500,50\n")
    spec = tmp_path / "s.yaml"
    spec.write_text(yaml.safe_dump({
        "axes": {"run.profile.run_up.seconds": [0.05, 0.1], "run.profile.run_up.from_rpm": [2000, 1]},
        "run": {"duration_s": 0.1, "profile": {"run_up": {"from_rpm": 2000, "to_rpm": 3000, "seconds": 0.1}}},
    }, sort_keys=False))  # fmt: skip
    assert main(["sweep", str(spec), "--out", str(tmp_path / "d"), "--serial", "--json"]) == 0
    index = pd.read_parquet(tmp_path / "d" / "index.parquet").sort_values("index")
    assert list(index["status"]) == ["ok", "invalid", "ok", "invalid"]
    assert all("below the model's minimum" in e for e in index["error"][index["status"] == "invalid"])
    for (_, row), seconds in zip(index[index["status"] == "ok"].iterrows(), (0.05, 0.1), strict=True):
        data = np.load(tmp_path / "d" / row["file"])
        rot = data["pinion_rotation_angle"]
        t = np.arange(rot.size) / 51200.0
        w0, w1 = rpm(2000), rpm(3000)
        ramp = np.where(t < seconds, w0 * t + 0.5 * (w1 - w0) / seconds * t**2,
                        w0 * seconds + 0.5 * (w1 - w0) * seconds + w1 * (t - seconds))  # fmt: skip
        assert abs((rot[-1] - rot[0]) - (ramp[-1] - ramp[0])) < 1e-3 * ramp[-1]
        assert "run_up" in row["label_profile_json"]
    spec.write_text(yaml.safe_dump({"axes": {"seed": [0]}, "run": {"duration_s": 0.1, "profile": "coast.csv"}}))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "e"), "--serial", "--json"]) == 0
    capsys.readouterr()
    row = pd.read_parquet(tmp_path / "e" / "index.parquet").iloc[0]
    assert row["status"] == "ok"
    data = np.load(tmp_path / "e" / row["file"])
    assert (data["pinion_rotation_angle"][-1] - data["pinion_rotation_angle"][0]) == pytest.approx(
        (rpm(3000) + rpm(2500)) / 2 * 0.1, rel=1e-3)


def test_order_tracking_turns_a_run_up_into_orders(ii_b):
    """Computed order tracking (cm.order_track) of a simulated run-up: the DTE's mesh component
    sits at order 28 (the pinion's teeth) in the order spectrum, sharp, though its frequency swept
    from 1400 to 1867 Hz; the order map's frames carry rising speeds."""
    from geardyn_ros import cm

    block, keep = run(ii_b, Profile.ramp(rpm(3000), rpm(4000), 0.4, 56.49), 0.4)
    edges = keep.tach_edges()["pinion"]
    tracked = cm.order_track(block.times, block["dte"], edges)
    orders, amp = cm.order_spectrum(tracked)
    assert orders[np.argmax(amp[orders > 0.5]) + np.count_nonzero(orders <= 0.5)] == pytest.approx(28.0)
    peak = amp[np.argmin(np.abs(orders - 28))]
    near = amp[(np.abs(orders - 28) > 0.6) & (np.abs(orders - 28) < 3)]
    assert peak > 20 * near.max()
    o, speeds, spectra = cm.order_map(block.times, block["dte"], edges, revs_per_frame=4)
    assert np.all(np.diff(speeds) > 0)
    assert speeds[0] > 3000 / 60
    assert speeds[-1] < 4000 / 60
    peaks = o[np.argmax(spectra[:, o > 0.5], axis=1) + np.count_nonzero(o <= 0.5)]
    np.testing.assert_allclose(peaks % 28, 0.0, atol=1e-9)


def _piecewise_reference(system, ops, starts, z0, t, *, t_cs=0.0, cycle0=0, rtol=1e-9):
    """States (len(t), 2 N) of DOP853 on the piecewise equations from z0 at t[0]: ops[k] in force
    from starts[k] on (starts[0] == t[0]), each mesh cycle with the model of the faulty teeth it has
    in mesh, the state and the phase continuous at each switch. ``t_cs`` is the start of the mesh
    cycle in progress at t[0] (under ops[0]) and ``cycle0`` its index since the start of the run."""
    from geardyn_ros.core.faults import FaultSchedule
    from geardyn_ros.core.model import tooth_faults
    from geardyn_ros.core.reference import reference_solution

    out = np.empty((t.size, z0.size))
    z, t_from = z0, t[0]
    for k, op in enumerate(ops):
        faults = tooth_faults(system.config.gear_errors, op)
        schedule = FaultSchedule(faults, system)
        t_c = system.geometry.mesh_period(op.speed)
        t_sw = starts[k + 1] if k + 1 < len(ops) else t[-1] + 1e-3 * t_c  # where the next op enters
        c = math.floor((t_from - t_cs) / t_c + 1e-12)
        while True:  # cycle by cycle: each with its own model
            c_start = t_cs + c * t_c
            a, b = max(t_from, c_start), min(t_sw, c_start + t_c)
            if b - a > 1e-12 * t_c:
                key = schedule.keys(np.array([cycle0 + c]))[0] if faults else ()
                model = system.model(op, key)
                sel = (t >= a) & (t < b)
                states = reference_solution(model, z, np.concatenate([t[sel], [b]]), rtol=rtol,
                                            t_start=c_start, t_from=a)  # fmt: skip
                out[sel] = states[:-1]
                z = states[-1]
            if b >= t_sw:
                break
            c += 1
        if k + 1 < len(ops):
            phase = ((t_sw - t_cs) / t_c) % 1.0
            cycle0 += math.floor((t_sw - t_cs) / t_c)  # the cycle in progress keeps its index
            t_from = t_sw
            t_cs = t_sw - phase * system.geometry.mesh_period(ops[k + 1].speed)
    return out


_OBSERVED = ("dte", "pinion_bearing_fx", "gear_bearing_fx", "pinion_bearing_fy", "gear_bearing_fy")


def _observed_blocks(blocks, sl=slice(None)):
    return np.column_stack([np.concatenate([b[c] for b in blocks])[sl] for c in _OBSERVED])


def _relative_rms(x, ref):
    """Per column: RMS of the error over the standard deviation of the reference (its mean is not
    signal: the DTE's static part would flatter the error)."""
    return np.sqrt(np.mean((x - ref) ** 2, axis=0)) / np.std(ref, axis=0)


def _observed(system, states):
    """DTE [m] and the four bearing forces [N] (pinion x, gear x, pinion y, gear y) from states."""
    m = system.model(OperatingCondition.from_config(system.config), ())
    n = m.n_dof
    q, v = states[:, :n], states[:, n : 2 * n]
    return np.column_stack([q @ m.g, -(m.K_bear * q + m.C_bear * v)[:, 1:]])


@pytest.mark.slow
@pytest.mark.parametrize("cracked", [False, True], ids=["healthy", "cracked"])
def test_held_blocks_are_exact_against_a_reference_across_switches(ii_b, cracked):
    """Each block's operating point is exact for its span: the stepper across three speed and
    torque changes — the first at a block boundary in the last 1/256 of a mesh cycle, where a
    switch once counted a cycle twice — against DOP853 on the same piecewise equations, switched
    at the same instants (each block's first sample, between grid nodes) with the phase continuous;
    with a root crack, every cycle with the cracked tooth in mesh on its own equations."""
    from geardyn_ros.core import Stepper
    from geardyn_ros.core.config import ToothFault

    g, fs, n = ii_b.geometry, 51200.0, 128
    speed1 = 2399.6 * g.base_pitch / g.r_bp  # 5.999 mesh cycles per block: the first switch at a cycle's end
    faults = (ToothFault(kind="root_crack", gear="pinion", tooth=2, crack_depth_m=0.001),) if cracked else None
    base = OperatingCondition.from_config(ii_b.config, speed=speed1, tooth_faults=faults)
    ops = [base] + [dataclasses.replace(base, speed=speed1 * f, torque=base.torque * m)
                    for f, m in ((1.03, 1.0), (0.98, 1.2), (1.04, 0.9))]  # fmt: skip
    st = Stepper(ii_b, base, sample_rate=fs)
    z0 = st._z_cs[:-1].copy()
    blocks = []
    for op in ops:
        if op is not base:
            st.set_operating_point(op)
        blocks.append(st.advance(n))
    if cracked:  # the cracked tooth meets the mesh inside the run: cycles on their own discretisations
        assert any(key for _, key in st._cache)
    t = np.arange(n * len(ops)) / fs
    ref = _observed(ii_b, _piecewise_reference(ii_b, ops, t[::n], z0, t, rtol=1e-8))
    assert _relative_rms(_observed_blocks(blocks), ref).max() < 1e-5  # 1.6e-6 against rtol 1e-10


_POSITIONS = ("pinion_x", "gear_x", "pinion_y", "gear_y")
_VELOCITIES = ("pinion_x_velocity", "gear_x_velocity", "pinion_y_velocity", "gear_y_velocity")


def _switch_errors(system, before, after, half, rtol=1e-8):
    """Relative RMS errors of the DTE and the bearing forces over the ``half`` samples either side of
    the switch between two consecutive blocks, against DOP853 started from the state published at
    the window's first sample (its phase and cycle index from the block's channels)."""
    pair = (before, after)
    ia = before.n - half
    ch = {c: np.concatenate([b[c] for b in pair])[ia : before.n + half]
          for c in ("pinion_angle", "pinion_speed", "mesh_phase", "mesh_cycle", *_POSITIONS, *_VELOCITIES)}  # fmt: skip
    t = np.concatenate([b.times for b in pair])[ia : before.n + half]
    a = system.split[0]
    z0 = np.array([ch["pinion_angle"][0] / a, *(ch[c][0] for c in _POSITIONS),
                   ch["pinion_speed"][0] / a, *(ch[c][0] for c in _VELOCITIES)])  # fmt: skip
    ops = [before.record.op, after.record.op]
    t_cs = t[0] - ch["mesh_phase"][0] * system.geometry.mesh_period(ops[0].speed)
    states = _piecewise_reference(system, ops, [t[0], after.t0], z0, t, t_cs=t_cs,
                                  cycle0=int(ch["mesh_cycle"][0]), rtol=rtol)  # fmt: skip
    return _relative_rms(_observed_blocks(pair, slice(ia, before.n + half)), _observed(system, states))


def _trajectory_ops(ii_b, case, base, block_seconds):
    """Per-block operating points of the issue's three trajectories (ProfileSource: each block the
    profile's mean over its span) and the candidate block boundaries to check."""
    w0, torque0 = base.speed, base.torque
    if case == "run_up":  # 10 % to 100 % of the default speed in 2 s
        profile, seconds, near = Profile.ramp(0.1 * w0, w0, 2.0, torque0), 2.0, (1, 100, 160)
    elif case == "torque_sine":  # +-40 % at 5 Hz
        tt = np.linspace(0.0, 0.2, 201)
        torque = torque0 * (1 + 0.4 * np.sin(2 * np.pi * 5.0 * tt))
        profile, seconds, near = Profile(time=tt, speed=np.full_like(tt, w0), torque=torque), 0.2, (1, 10)
    else:  # a step of +40 % in torque: from the first boundary checked on
        return None, (5,)
    source = ProfileSource(profile, base, block_seconds=block_seconds)
    n_blocks = round(seconds / block_seconds)
    return [source.at(k, k * block_seconds, base) for k in range(n_blocks)], near


@pytest.mark.slow
@pytest.mark.parametrize("cracked", [False, True], ids=["healthy", "cracked"])
@pytest.mark.parametrize("case", ["run_up", "torque_sine", "torque_step"])
def test_trajectories_against_an_independent_reference(ii_b, case, cracked):
    """The issue's accuracy cases at the node's defaults (51.2 kHz, 10 ms blocks): a run-up from 10 %
    to 100 % of the default speed in 2 s, a torque sine of +-40 % at 5 Hz and a torque step, healthy
    and with a root crack. Each block holds the profile's mean over its span (the documented
    zero-order hold); the DTE and the four bearing forces around block switches along the run — with
    the crack, switches inside a cycle the cracked tooth is in mesh — are within 1e-4 relative RMS of
    DOP853 on the same piecewise equations started from the published state."""
    from geardyn_ros.core import Stepper
    from geardyn_ros.core.config import ToothFault
    from geardyn_ros.core.faults import FaultSchedule
    from geardyn_ros.core.model import tooth_faults

    fs, n = 51200.0, 512
    faults = (ToothFault(kind="root_crack", gear="pinion", tooth=2, crack_depth_m=0.001),) if cracked else None
    base = OperatingCondition.from_config(ii_b.config, tooth_faults=faults)
    ops, near = _trajectory_ops(ii_b, case, base, n / fs)
    schedule = FaultSchedule(tooth_faults(ii_b.config.gear_errors, base), ii_b)

    st = Stepper(ii_b, ops[0] if ops else base, sample_rate=fs)
    blocks, checked, near = [st.advance(n)], [], list(near)
    while len(checked) < len(near):
        k = len(blocks)
        assert ops is None or k < len(ops), f"no boundary to check after block {near[len(checked)]}"
        # a candidate boundary; with the crack, one inside a cycle with the cracked tooth in mesh
        found = k >= near[len(checked)] and (not cracked or bool(schedule.keys(blocks[-1]["mesh_cycle"][-1:])[0]))
        if found:
            checked.append(k)
        if ops is not None:
            st.set_operating_point(ops[k])
        elif found:  # the step enters at the boundary found
            st.set_operating_point(dataclasses.replace(base, torque=1.4 * base.torque))
        blocks.append(st.advance(n))
    for k in checked:
        before, after = blocks[k - 1], blocks[k]
        assert before.record.op != after.record.op
        err = _switch_errors(ii_b, before, after, half=64)
        assert err.max() < 1e-4, (k, err)


def _run_with_threads(system, profile, seconds, threads, faults=()):
    s = RunSettings()
    keep = Collector()
    op = OperatingCondition.from_config(system.config, tooth_faults=faults)
    engine = Engine(system, s, ProfileSource(profile, op, block_seconds=s.block_seconds), build_threads=threads)
    engine.run([keep], samples=round(seconds * s.sample_rate))
    return keep.result(), engine.stepper


@pytest.mark.parametrize("case", ["healthy", "cracked", "contact_loss"])
def test_build_threads_give_the_same_run_bit_for_bit(ii_b, case, monkeypatch):
    """Points built ahead in threads (and by the stepping thread while it would wait) are the points
    built in line: a run-up's every channel and record is the same to the last bit, with a cracked
    tooth (its fault keys estimated ahead from the mesh periods: little more is built than in line)
    and through contact losses (the contact states, built in line, on top of discretisations built
    in threads)."""
    builds = []
    build = DiscreteCycle.build.__func__
    monkeypatch.setattr(DiscreteCycle, "build", classmethod(lambda cls, *a, **k: builds.append(1) or build(cls, *a, **k)))
    if case == "contact_loss":
        system = GearSystem.from_config(load_example("example_ii_a"))
        profile, faults = Profile.ramp(rpm(9000), rpm(9600), 0.2, 11.3), ()
    else:
        system = ii_b
        faults = () if case == "healthy" else (ToothFault(kind="root_crack", gear="pinion", tooth=3,
                                                          crack_depth_m=0.001),)  # fmt: skip
        profile = Profile.ramp(rpm(1000), rpm(5000), 0.25, 56.49)
    serial, st0 = _run_with_threads(system, profile, 0.25, 0, faults)
    in_line = len(builds)
    ahead, st2 = _run_with_threads(system, profile, 0.25, 2, faults)
    assert len(builds) - in_line <= 1.2 * in_line
    assert serial.channels.keys() == ahead.channels.keys()
    for name, v in serial.channels.items():
        assert np.array_equal(v, ahead.channels[name], equal_nan=True), name
    assert serial.record == ahead.record
    assert st0.contact_events == st2.contact_events
    if case == "contact_loss":
        assert st2.contact_events > 0
    # every announced build was taken, or dropped once its point was left (the fault keys of the
    # cycle margin a block did not meet); the last point's stay until the next announcement
    assert all(k[0] == st2.op for k in st2._futures)


def test_a_planned_sources_next_points_are_asked_ahead_once_each_in_order(ii_b, monkeypatch):
    """A profile's points are asked a batch ahead (``planned``) so the build threads start on them
    sooner: each block's point is asked once, in block order, never beyond the run, and the run is
    the one asked block by block to the last bit."""
    asked = []
    at = ProfileSource.at
    monkeypatch.setattr(ProfileSource, "at", lambda self, block, t, cur: asked.append(block) or at(self, block, t, cur))
    seen = []  # how many blocks' points were asked when each batch's builds were announced
    prefetch = Stepper.prefetch
    monkeypatch.setattr(Stepper, "prefetch", lambda self, ops, dt: seen.append(len(asked)) or prefetch(self, ops, dt))
    profile, faults = Profile.ramp(rpm(2000), rpm(2600), 0.25, 56.49), (CRACK,)
    planned, _ = _run_with_threads(ii_b, profile, 0.25, 1, faults)
    assert asked == list(range(25))
    assert seen == [20, 25, 25]  # (10 blocks a batch, the next batch's asked with it; not beyond the run)
    monkeypatch.setattr(ProfileSource, "planned", False)
    in_turn, _ = _run_with_threads(ii_b, profile, 0.25, 1, faults)
    for name, v in in_turn.channels.items():
        assert np.array_equal(v, planned.channels[name], equal_nan=True), name
    assert in_turn.record == planned.record


def test_prefetch_drops_what_is_no_longer_ahead(ii_b):
    st = Stepper(ii_b, OperatingCondition.from_config(ii_b.config), build_threads=1)
    a = dataclasses.replace(st.op, speed=1.1 * st.op.speed)
    b = dataclasses.replace(st.op, speed=1.2 * st.op.speed)
    st.prefetch([st.op, a, a], 0.01)  # (the point in force is not built again)
    assert set(st._futures) == {(a, ())}
    st.prefetch([b], 0.01)
    assert set(st._futures) == {(b, ())}
    st.set_operating_point(b)
    st.advance(512)
    assert not st._futures
    assert (b, ()) in st._cache
    assert Stepper(ii_b, st.op)._pool is None  # no threads unless asked for


@pytest.mark.parametrize("bad", [-1, 65, 1.5])
def test_build_threads_out_of_range_are_refused(ii_b, bad):
    with pytest.raises(ValueError, match=r"build_threads = .* allowed: an integer from 0 to 64"):
        Stepper(ii_b, OperatingCondition.from_config(ii_b.config), build_threads=bad)


def test_simulate_refuses_a_bad_build_threads(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--build-threads", "-2"])
    assert "--build-threads: -2 is not allowed; allowed: 0 to 64" in capsys.readouterr().err


def test_a_run_up_keeps_its_cache_within_its_bytes(ii_b, monkeypatch):
    """A run-up meets a new point every block: the cache drops the oldest points once its arrays pass
    CACHE_BYTES (here four points' worth), keeps the point in force, and counts its bytes right."""
    st = Stepper(ii_b, OperatingCondition.from_config(ii_b.config))
    per_point = st._current_disc().nbytes
    monkeypatch.setattr(stepper_module, "CACHE_BYTES", 4 * per_point)
    for i in range(1, 10):
        st.set_operating_point(dataclasses.replace(st.op, speed=(1 + 0.01 * i) * st.op.speed))
        st.advance(512)
        assert st._cached_bytes == sum(d.nbytes for d in st._cache.values()) <= 4 * per_point
        assert (st.op, ()) in st._cache
    assert len(st._cache) >= 3  # (dropped down to three quarters, not emptied)


CRACK = ToothFault(kind="root_crack", gear="pinion", tooth=2, crack_depth_m=0.001)


def test_a_run_ups_family_points_leave_the_cache_with_their_operating_point(ii_b, monkeypatch):
    """A trajectory does not come back to a point: a speed family's points stay cached only while
    their operating point is in force (their memory then serves the next points), exact builds as
    long as the cache's bytes allow; the bytes counted are those of what is cached."""
    engine, family = _family_run(ii_b, monkeypatch)
    st = engine.stepper
    assert len(family) >= 15  # (10 blocks, the healthy key and the crack's)
    cached = [d for d in st._cache.values() if d.deferred is not None]
    assert cached
    assert all(d.model.op == st.op for d in cached)
    assert {k[0] for k in st._passing} == {st.op}
    assert st._cached_bytes == sum(st._sizes.values())
    assert set(st._sizes) == set(st._cache)


def _balanced(disc, X):
    d = disc.balance
    return X * d[None, None, :] / d[None, :, None]


@pytest.mark.parametrize("cracked", [False, True])
def test_a_speed_family_gives_the_exact_discretisation_to_1e_6(ii_b, cracked):
    """A run-up's point from its speed family (members at mesh periods 1.05 ** k s, cubic in the
    mesh period) is the exact build of its model to 1e-6: node products, Hermite coefficients and
    friction at the interval ends; the grid and the stiffness exactly. Across the run-up 1000 to
    5000 rpm (its 1024, 512 and 256 intervals), healthy and with a cracked tooth in mesh; a handful
    of members serves many points."""
    from geardyn_ros.core.speed_family import SpeedFamilies

    base = OperatingCondition.from_config(ii_b.config, speed=rpm(1000), acceleration=120.0)
    key = ((1, CRACK),) if cracked else ()  # (the cracked tooth in mesh in slot 1)
    families, previous, intervals = SpeedFamilies(ii_b), base, set()
    coarse, run_up = np.linspace(1000, 5000, 25), 2000 + 11.4 * np.arange(1, 20)  # (a block's step at 2000 rpm)
    for i, speed in enumerate(np.concatenate([coarse[1:], run_up])):
        if i == coarse.size - 1:
            before = families.built
        op = dataclasses.replace(base, speed=rpm(speed))
        fam, exact = families.disc(op, key, previous), DiscreteCycle.build(ii_b.model(op, key))
        previous = op
        assert fam is not None
        assert np.array_equal(fam.s_nodes, exact.s_nodes)
        assert np.array_equal(fam.kS, exact.kS)
        assert np.array_equal(fam.kcE, exact.kcE)
        P, Pe = _balanced(exact, fam.P), _balanced(exact, exact.P)
        assert np.abs(P - Pe).max() < 1e-6 * np.abs(Pe).max()
        assert np.abs(fam.complete().C - exact.C).max() < 1e-6 * np.abs(exact.C).max()
        assert np.abs(fam.musS - exact.musS).max() < 1e-6 * np.abs(exact.musS).max()
        intervals.add(exact.intervals)
    assert len(intervals) == 3
    assert families.built - before <= 4  # (19 points)


def test_only_a_speed_trajectory_takes_a_family(ii_b):
    """A standing point, a step (no acceleration), and a change of anything but the speed between
    two points keep exact builds; a trajectory's first point (none before it) takes its family."""
    from geardyn_ros.core.speed_family import SpeedFamilies

    families = SpeedFamilies(ii_b)
    a = OperatingCondition.from_config(ii_b.config, speed=rpm(3000), acceleration=100.0)
    b = dataclasses.replace(a, speed=rpm(3010))
    assert families.disc(b, (), a) is not None
    assert families.disc(b, (), None) is not None
    assert families.disc(dataclasses.replace(b, acceleration=0.0), (), None) is None
    assert families.disc(dataclasses.replace(b, acceleration=0.0), (), dataclasses.replace(a, acceleration=0.0)) is None
    assert families.disc(dataclasses.replace(b, torque=60.0), (), a) is None
    # (a profile's block means of one torque differ by rounding: the same family)
    assert families.disc(dataclasses.replace(b, torque=a.torque * (1 + 4e-16)), (), a) is not None
    assert families.disc(dataclasses.replace(b, oil_temp_c=70.0), (), a) is None
    assert families.disc(dataclasses.replace(b, acceleration=101.0), (), a) is None


@pytest.mark.parametrize("cracked", [False, True])
def test_a_run_up_from_its_families_is_the_exact_one(ii_b, cracked, monkeypatch):
    """A 0.3 s run-up through the engine (2000 to 3000 rpm) builds a few exact points and family
    members, fewer than an exact point a block (and fault key), and its channels are those of the
    run with an exact build for every block to 1e-6 of their range."""
    from geardyn_ros.core import speed_family

    faults = (CRACK,) if cracked else ()
    op = OperatingCondition.from_config(ii_b.config, tooth_faults=faults)
    s = RunSettings()
    profile = Profile.ramp(rpm(2000), rpm(3000), 0.3, op.torque)
    builds = []
    real = DiscreteCycle.build.__func__
    monkeypatch.setattr(DiscreteCycle, "build", classmethod(lambda cls, m, **kw: builds.append(1) or real(cls, m, **kw)))
    members = []
    real_member = speed_family.SpeedFamilies._build
    monkeypatch.setattr(speed_family.SpeedFamilies, "_build", lambda self, *a: members.append(1) or real_member(self, *a))

    def run():
        keep = Collector()
        Engine(ii_b, s, ProfileSource(profile, op, block_seconds=s.block_seconds)).run(
            [keep], samples=round(0.3 * s.sample_rate))
        return keep.result()

    fam = run()
    family_builds, member_builds = len(builds), len(members)
    monkeypatch.setattr(speed_family.SpeedFamilies, "disc", lambda self, *a: None)
    builds.clear()
    exact = run()
    # (measured: healthy 2 exact builds and 15 members against 30 builds; cracked 7 and 57 against 73)
    assert family_builds + member_builds < (0.6 if not cracked else 0.95) * len(builds)
    for name in ("dte", "mesh_normal_force", "pinion_bearing_fx", "gear_bearing_fy", "pinion_angle"):
        a, b = fam[name], exact[name]
        assert np.abs(a - b).max() < 1e-6 * np.ptp(b), name


def _family_run(ii_b, monkeypatch, seconds: float = 0.1) -> tuple[Engine, list]:
    """A cracked run-up from 2000 rpm, 500 rpm a second, and the speed families' points its stepper
    cached (each while its operating point was in force)."""
    stored = []
    store = stepper_module.Stepper._store
    monkeypatch.setattr(stepper_module.Stepper, "_store",
                        lambda self, op, key, disc, *a: stored.append(disc) or store(self, op, key, disc, *a))  # fmt: skip
    op = OperatingCondition.from_config(ii_b.config, tooth_faults=(CRACK,))
    s = RunSettings()
    ramp = Profile.ramp(rpm(2000), rpm(2000 + 5000 * seconds), seconds, op.torque)
    engine = Engine(ii_b, s, ProfileSource(ramp, op, block_seconds=s.block_seconds))
    engine.run([Collector(keep=1)], samples=round(seconds * s.sample_rate))
    return engine, [d for d in stored if d.deferred is not None]


def test_a_family_points_samples_are_its_hermite_interpolants_without_its_coefficients(ii_b, monkeypatch):
    """A speed family's point samples its states from its node states and their derivatives
    (``sample_cycle_direct``) without forming its Hermite coefficients, a block switch's one
    interval aside (``DeferredHermite``): the interpolant of the coefficients (``states``) to
    rounding. Those formed are the same as formed all at once, in order."""
    _, deferred = _family_run(ii_b, monkeypatch)
    assert len(deferred) >= 15  # (10 blocks, the healthy key and the crack's; measured 18)
    assert max(d.deferred.done.sum() for d in deferred) <= 2
    rng = np.random.default_rng(3)
    for disc in deferred:
        d = disc.deferred
        formed = d.done.copy()
        C = np.empty_like(disc.C)
        dataclasses.replace(d).fill(np.arange(disc.intervals), disc.P, C)
        assert np.array_equal(C[formed], disc.C[formed])
        phases = rng.uniform(0.0, disc.s_nodes[-1], 64)
        cyc = np.zeros(64, dtype=np.int64)
        Z0 = disc.steady_state()[None]
        z, ste = np.empty((64, Z0.shape[1] - 1)), np.empty(64)
        disc.sample(np.arange(64), phases, cyc, Z0, math.inf, z, np.empty((64, disc._columns)), ste)
        ref = disc.states(*disc.locate(phases), cyc, Z0)  # (from the coefficients, formed for it)
        err = np.abs(z - ref).max(axis=0) / np.abs(ref).max(axis=0)  # (each state)
        assert err.max() < 1e-12, err  # (measured: 1.5e-14)


def test_a_fault_keys_point_walks_the_healthy_points_products_where_they_agree(ii_b):
    """A fault key's point on a speed trajectory (``FaultCycle``) shares the healthy key's node
    products where their transitions agree: a root crack changes the last 22 of 514 intervals with
    the crack entering the mesh, none of the healthy ones with it in mid-mesh, the first 315 with it
    leaving. Its node states and cycle ends are those of its own node products to 1e-12."""
    from geardyn_ros.core.speed_family import FaultCycle, SpeedFamilies

    families = SpeedFamilies(ii_b)
    a = OperatingCondition.from_config(ii_b.config, tooth_faults=(CRACK,), speed=rpm(3000), acceleration=100.0)
    b = dataclasses.replace(a, speed=rpm(3012))
    z0 = families.disc(b, (), a).steady_state()
    ranges = []
    for slot in (2, 1, 0):  # entering, mid-mesh, leaving
        point = families.disc(b, ((slot, CRACK),), a)
        assert isinstance(point, FaultCycle)
        ranges.append((point._a, point._b))
        nodes = point.nodes(z0)
        own = np.einsum("jrc,c->jr", point.full.P, z0)
        assert (np.abs(nodes - own).max(axis=0) / np.abs(own).max(axis=0)).max() < 1e-12
        ends = np.empty((3, z0.size))
        point.cycle_starts(z0, ends)
        assert np.allclose(ends[2], point.full.monodromy @ (point.full.monodromy @ z0), rtol=1e-12, atol=0.0)
    assert ranges == [(492, 514), (0, 514), (0, 315)]


def test_a_build_thread_forms_what_a_block_switch_asks_of_a_fault_keys_point(ii_b):
    """A block switch inside a fault key's cycle asks for that point's own node products
    (``FaultCycle.full``): the build threads are asked to form them ahead for the keys of the
    cycles in progress where the blocks start and end (``_wanted``), and do (``_build_ahead``)."""
    from geardyn_ros.core.speed_family import FaultCycle

    op = OperatingCondition.from_config(ii_b.config, tooth_faults=(CRACK,), speed=rpm(3000), acceleration=100.0)
    st = Stepper(ii_b, op, build_threads=1)
    st.advance(512)
    ops = [dataclasses.replace(op, speed=rpm(3000) + 1.0 * (i + 1)) for i in range(10)]
    wanted = st._wanted(ops, 0.01)
    switched = [(o, key) for (o, key), switch in wanted.items() if switch and key]
    assert switched
    assert len(switched) < sum(1 for _, key in wanted if key)  # (not every fault key's point)
    o, key = switched[0]
    ahead = st._build_ahead(o, key, st._previous[o], True)
    assert isinstance(ahead, FaultCycle)
    assert ahead._full is not None
    assert st._build_ahead(o, key, st._previous[o], False)._full is None
