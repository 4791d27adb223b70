"""Unilateral contact with backlash: teeth separate, coast flanks strike, the mesh never pulls.

The case with separations every mesh cycle is the issue's: Example II-A at 11.3 N m (100 lb in),
9 400 rpm, near the primary resonance, where the linear model's mesh force swings negative."""

from __future__ import annotations

import math

import numpy as np
import pytest

from geardyn_ros.core.loading import load_example
from geardyn_ros.core.model import GearSystem, OperatingCondition
from geardyn_ros.core.reference import contact_reference_solution
from geardyn_ros.core.stepper import Stepper

LIGHT = {"speed": 9400 * math.pi / 30, "torque": 11.3}
_POSITIONS = ("pinion_x", "gear_x", "pinion_y", "gear_y")
_OBSERVED = ("dte", "pinion_bearing_fx", "gear_bearing_fx", "pinion_bearing_fy", "gear_bearing_fy")


def _with_backlash(cfg, backlash):
    return cfg.model_copy(update={"pair": cfg.pair.model_copy(update={"backlash_m": backlash})})


def _run(system, op, blocks, n=512):
    st = Stepper(system, op)
    out = [st.advance(n) for _ in range(blocks)]
    return st, {k: np.concatenate([b[k] for b in out]) for k in out[0].channels}


def _pairs(ch):
    return [k for k in ch if k.startswith("pair") and k.endswith("_normal_load")]


@pytest.fixture(scope="module")
def ii_a():
    return GearSystem.from_config(load_example("example_ii_a"))


def test_where_contact_is_kept_the_model_is_the_linear_one():
    """Example II-B at its default point never separates: the nonlinear contact gives the LTV model's
    samples exactly (the same discretisation, no contact change), only with no pair load below zero
    (the linear model's entering pair dips to -3e-5 N, within the contact tolerance)."""
    system = GearSystem.from_config(load_example("example_ii_b"))
    lin_op = OperatingCondition.from_config(system.config, contact="linear")
    st, nl = _run(system, OperatingCondition.from_config(system.config), 20)
    _, lin = _run(system, lin_op, 20)
    assert st.contact_events == 0
    for name in (*_OBSERVED, "mesh_stiffness", "pinion_x", "gear_y"):
        np.testing.assert_array_equal(nl[name], lin[name])
    np.testing.assert_allclose(nl["mesh_normal_force"], lin["mesh_normal_force"], rtol=0, atol=1e-3)
    assert min(lin[k].min() for k in _pairs(lin)) < 0 <= min(nl[k].min() for k in _pairs(nl))
    assert np.all(nl["contact_state"] == 1)
    assert np.all(nl["mesh_back_force"] == 0)


def test_a_pair_barely_pulling_is_not_switched_and_that_costs_nothing_measurable(monkeypatch):
    """Example II-B at 471.5 rad/s and 76.1 N m: a pair at the end of its contact pulls by up to 0.1 %
    of the mesh load, four times a block. Those changes are not switched (the contact tolerance,
    1e-3 of the static mesh load); switching them (a tolerance of 1e-5) changes the DTE and the
    bearing forces by less than 5e-5 of their variation, within the model's accuracy against its
    reference (tests below), at a cost of 0.46 ms each in real time."""
    import geardyn_ros.core.stepper as stepper

    system = GearSystem.from_config(load_example("example_ii_b"))
    op = OperatingCondition.from_config(system.config, speed=471.5, torque=76.1)
    st, kept = _run(system, op, 40)
    assert stepper.CONTACT_TOLERANCE == 1e-3
    assert st.contact_events == 0
    monkeypatch.setattr(stepper, "CONTACT_TOLERANCE", 1e-5)
    st, switched = _run(GearSystem.from_config(system.config), op, 40)
    assert st.contact_events > 100  # the pair does pull, by more than 1e-5 of the load
    for name in _OBSERVED:
        err = np.sqrt(np.mean((kept[name] - switched[name]) ** 2)) / switched[name].std()
        assert err < 5e-5, (name, err)


def test_light_load_near_resonance_separates_and_the_mesh_never_pulls(ii_a):
    """The linear model's mesh force goes negative at 9 400 rpm (the issue: -134 N); with unilateral
    contact no pair or mesh force is negative, the teeth separate in every mesh cycle and strike
    again, and the drive flanks carry the load between."""
    op = OperatingCondition.from_config(ii_a.config, **LIGHT)
    _, lin = _run(ii_a, OperatingCondition.from_config(ii_a.config, contact="linear", **LIGHT), 20)
    st, nl = _run(ii_a, op, 20)
    assert lin["mesh_normal_force"].min() < -100.0
    for name in ("mesh_normal_force", "mesh_back_force", *_pairs(nl)):
        assert nl[name].min() >= 0.0, name
    separated = nl["contact_state"] == 0
    assert 0.2 < separated.mean() < 0.8
    cycles = nl["mesh_cycle"].astype(int)
    last = cycles[-1] - 1  # complete cycles after the start-up
    every = np.unique(cycles[separated & (cycles > 20) & (cycles < last)])
    assert every.size == last - 21  # a separation in every mesh cycle
    assert st.contact_events > 2 * every.size  # a separation and an impact per cycle at least
    # a separated mesh carries nothing: no force where the state says free flight
    assert np.all(nl["mesh_normal_force"][separated] == 0.0)


@pytest.mark.slow
@pytest.mark.parametrize("backlash", [None, 5e-6], ids=["drive_only", "coast_strikes"])
def test_contact_changes_against_an_event_reference(ii_a, backlash):
    """Against solve_ivp (DOP853, rtol 1e-9) with event detection on the same piecewise equations,
    from the state the stepper published: relative RMS error of the DTE and bearing forces <= 1e-4
    over 5 ms (22 mesh cycles) with separations in every mesh cycle (and, with 5 um of backlash,
    coast-flank impacts too). Measured over 10 ms: 4e-6 to 1.3e-5, and 3e-5 with the coast strikes."""
    system = ii_a if backlash is None else GearSystem.from_config(_with_backlash(ii_a.config, backlash))
    op = OperatingCondition.from_config(system.config, **LIGHT)
    st = Stepper(system, op)
    for _ in range(20):
        st.advance(512)
    regime = st._regime
    block = st.advance(256)
    ch = block.channels
    assert (ch["contact_state"] == 0).any()
    if backlash is not None:
        assert (ch["contact_state"] == -1).mean() > 0.2
    a, _ = system.split
    z0 = np.array([ch["pinion_angle"][0] / a, *(ch[c][0] for c in _POSITIONS),
                   ch["pinion_speed"][0] / a, *(ch[c + "_velocity"][0] for c in _POSITIONS)])  # fmt: skip
    t = block.times
    t_start = t[0] - ch["mesh_phase"][0] * system.geometry.mesh_period(op.speed)
    ref = contact_reference_solution(system, op, z0, regime, t, t_start=t_start, tol=st._tol, rtol=1e-9)
    m = system.model(op)
    q, v = ref[:, :5], ref[:, 5:]
    expected = np.column_stack([q @ m.g, -(m.K_bear * q + m.C_bear * v)[:, 1:]])
    got = np.column_stack([ch[c] for c in _OBSERVED])
    error = np.sqrt(np.mean((got - expected) ** 2, axis=0)) / np.std(expected, axis=0)
    assert error.max() < 1e-4, error


def test_backlash_defaults_to_what_the_tooth_thicknesses_leave(ii_a):
    """II-A's teeth are 4.8514 mm thick on the reference circle (pi m / 2 = 4.9873 mm): at the
    standard centre distance that leaves (pi m - 2 s) cos(20 deg) = 0.2554 mm along the LOA."""
    m = ii_a.geometry.module
    expected = (math.pi * m - 2 * 4.8514e-3) * math.cos(ii_a.geometry.operating_pressure_angle)
    assert ii_a.backlash == pytest.approx(expected, rel=1e-9)
    assert ii_a.backlash == pytest.approx(2.554e-4, rel=1e-3)
    given = GearSystem.from_config(_with_backlash(ii_a.config, 1e-5))
    assert given.backlash == 1e-5


def test_bad_backlash_is_refused_with_field_value_and_range(ii_a):
    from geardyn_ros.core.config import ConfigError, GearboxConfig

    data = ii_a.config.model_dump()
    data["pair"]["backlash_m"] = -1e-6
    with pytest.raises(ValueError, match=r"backlash_m[\s\S]*-1e-06[\s\S]*0 to 0.005 m"):
        GearboxConfig.model_validate(data)
    with pytest.raises(ValueError, match=r"pair.backlash_m: backlash = 0.00495 m is outside the allowed range 0 "
                                         r"to 0.0048\d+ m \(the gear's tooth space"):  # fmt: skip
        GearSystem.from_config(_with_backlash(ii_a.config, 4.95e-3))
    # too thick to mesh: the derived backlash is negative, the message says what to set
    pinion = ii_a.config.pinion.model_copy(update={"tooth_thickness_m": 5.2e-3})
    thick = ii_a.config.model_copy(update={"pinion": pinion})
    with pytest.raises(ValueError, match=r"too thick to mesh at this centre distance: set pair\.backlash_m"):
        GearSystem.from_config(thick)
    # ... which the linear model does not need
    linear = thick.model_copy(update={"pair": thick.pair.model_copy(update={"contact": "linear"})})
    system = GearSystem.from_config(linear)
    system.model(OperatingCondition.from_config(linear))
    with pytest.raises(ValueError, match="too thick to mesh"):
        system.model(OperatingCondition.from_config(linear, contact="nonlinear"))
    assert issubclass(ConfigError, ValueError)


def test_contact_choice_is_checked():
    with pytest.raises(ValueError, match="contact = 'stiff' is not one of nonlinear, linear"):
        OperatingCondition(speed=100.0, torque=1.0, contact="stiff")


def test_simulate_truth_bag_metadata_and_diagnostics_carry_the_contact_state(tmp_path, capsys, status_sink):
    """`geardyn simulate --out` at the light load: the summary, every truth message and the bag's
    metadata carry the contact model, the fractions of time separated and on the coast flanks and the
    impacts; /diagnostics warns with the fraction. `--contact linear` is the paper's model."""
    import json

    from bagtools import decoded

    from geardyn_ros.bag import Bag
    from geardyn_ros.cli import main
    from geardyn_ros.engine import Constant, Engine, RunSettings
    from geardyn_ros.ros.messages import diagnostics

    bag = tmp_path / "light.mcap"
    light = ["--example", "example_ii_a", "--torque-nm", "11.3", "--speed-rpm", "9400", "--duration", "0.05"]
    assert main(["simulate", *light, "--out", str(bag), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["contact"] == "nonlinear"
    assert 0.2 < res["separation_fraction"] < 0.8
    truth = decoded(bag)["/gearbox/truth"]
    assert {t.contact_model for t in truth} == {"nonlinear"}
    assert all(0.2 < t.separation_fraction < 0.8 for t in truth[1:])
    assert all(t.back_contact_fraction == 0.0 for t in truth)  # 0.26 mm of backlash: no coast strike
    cycles = 0.01 * 9400 / 60 * 28  # per block
    assert all(t.impacts >= 0.9 * cycles for t in truth[1:])  # a strike every mesh cycle
    meta = Bag(bag).info().metadata["geardyn.contact"]
    assert meta["contact"] == "nonlinear"
    assert float(meta["separation_fraction"]) == pytest.approx(
        np.mean([t.separation_fraction for t in truth]), rel=1e-9)  # fmt: skip
    assert int(meta["impacts"]) == sum(t.impacts for t in truth)
    assert main(["simulate", *light, "--contact", "linear", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["contact"], res["separation_fraction"]) == ("linear", 0.0)
    system = GearSystem.from_config(load_example("example_ii_a"))
    op = OperatingCondition.from_config(system.config, **LIGHT)
    Engine(system, RunSettings(), Constant(op)).run([status_sink], samples=10 * 512, status_period=0.05)
    status = diagnostics(status_sink.seen[-1], name="gearbox").status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert status.level == status.WARN
    assert "contact loss: teeth separated" in status.message
    assert values["contact_model"] == "nonlinear"
    assert 0.2 < float(values["contact_separation_fraction"]) < 0.8
    assert int(values["contact_impacts"]) > 0


def test_sweep_labels_carry_the_contact_state(tmp_path):
    """A sweep over the contact model and the backlash at the light load: each run's index row says
    which contact model ran, the backlash, the fractions of time separated / on the coast flanks and
    the impacts."""
    from geardyn_ros.sweep.driver import read_index, run_sweep
    from geardyn_ros.sweep.spec import parse_sweep

    data = {
        "base": "example_ii_a",
        "set": {"operating_point.pinion_torque_n_m": 11.3, "operating_point.pinion_speed_rad_per_s": LIGHT["speed"]},
        "axes": {"pair.contact": ["linear", "nonlinear", "nonlinear"], "pair.backlash_m": [1e-4, 1e-4, 5e-6]},
        "combine": "zip",
        "run": {"duration_s": 0.05, "discard_s": 0.02},
    }
    res = run_sweep(parse_sweep(data), tmp_path, serial=True, progress=False)
    assert res.ok == 3
    df = read_index(tmp_path)
    assert list(df["label_contact"]) == ["linear", "nonlinear", "nonlinear"]
    assert np.isnan(df["label_backlash_m"][0])
    assert list(df["label_backlash_m"][1:]) == [1e-4, 5e-6]
    assert df["label_separation_fraction"][0] == 0.0
    assert df["label_separation_fraction"][1] > 0.2
    assert df["label_back_contact_fraction"][1] == 0.0 < df["label_back_contact_fraction"][2]
    assert df["label_impacts"][0] == 0 < df["label_impacts"][1]


@pytest.mark.slow
def test_the_sweep_tool_shows_the_hysteresis_with_slow_profile_runs(tmp_path):
    """Two runs of one sweep, a run-up and a coast-down through the primary resonance at 100 lb in:
    between the jumps the coast-down stays on the separating, large-amplitude branch while the
    run-up stays on the small one (the band of `geardyn validate`'s stepped sweeps)."""
    from geardyn_ros.sweep.driver import read_index, run_sweep
    from geardyn_ros.sweep.spec import parse_sweep

    data = {
        "base": "example_ii_a",
        "set": {"operating_point.pinion_torque_n_m": 11.3},
        "axes": {"run.profile": [{"run_up": {"from_rpm": 5000, "to_rpm": 10000, "seconds": 0.5}},
                                 {"coast_down": {"from_rpm": 10000, "to_rpm": 5000, "seconds": 0.5}}]},
        "run": {"duration_s": 0.5},
        "outputs": {"npz": True, "features": False},
    }  # fmt: skip
    assert run_sweep(parse_sweep(data), tmp_path, serial=True, progress=False).ok == 2
    df = read_index(tmp_path)
    rms = []
    for files in df["files"]:
        run = np.load(tmp_path / files.split(",")[0])
        rpm = np.gradient(run["pinion_rotation_angle"], run["t"]) * 30 / np.pi
        rms.append(run["dte"][(rpm > 7000) & (rpm < 8000)].std())
    up, down = rms
    assert down > 3 * up
    assert df["label_separation_fraction"][1] > df["label_separation_fraction"][0]
