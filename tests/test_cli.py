"""The geardyn command line: JSON contracts of info, friction and simulate; errors."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from geardyn_ros.cli import main


def run_json(capsys, *args):
    assert main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_info_json(capsys):
    res = run_json(capsys, "info", "--example", "example_i", "--speed-rpm", "1000")
    for key in ("contact_ratio", "base_pitch_m", "mesh_period_s", "mesh_frequency_hz",
                "mean_mesh_stiffness_n_per_m", "natural_frequencies_hz", "natural_frequencies_3dof_hz",
                "sdof_natural_frequency_hz", "ste_harmonics_m"):  # fmt: skip
        assert key in res
    assert res["contact_ratio"] == pytest.approx(1.43, abs=0.01)
    assert res["mesh_frequency_hz"] == pytest.approx(416.667, abs=1e-3)
    assert len(res["natural_frequencies_hz"]) == 5
    assert len(res["natural_frequencies_3dof_hz"]) == 3
    assert len(res["ste_harmonics_m"]) == 5
    assert all(a >= 0 for a in res["ste_harmonics_m"])


def test_info_default_is_example_ii_b(capsys):
    res = run_json(capsys, "info")
    assert res["name"] == "example_ii_b"
    # its SKF 6205 bearings' characteristic frequencies at 4875 rpm (81.25 Hz)
    assert res["bearings"]["pinion"]["bpfo_hz"] == pytest.approx(3.5848 * 81.25, rel=1e-4)
    assert res["bearings"]["gear"]["bsf_hz"] == pytest.approx(2.3567 * 81.25, rel=1e-4)
    assert res["mesh_frequency_hz"] == pytest.approx(2275.0)


def test_friction_json(capsys):
    res = run_json(capsys, "friction", "--example", "example_ii_a", "--torque-nm", "56.49", "--oil-temp-c", "40",
                   "--speed-rpm", "4875")  # fmt: skip
    assert res["mu_mean"] == pytest.approx(0.032, rel=0.1)  # Table 3, 104 degF, 500 lb in
    assert len(res["roll_angle_rad"]) == len(res["mu"]) > 10


def test_simulate_json_and_npz(capsys, tmp_path):
    out = tmp_path / "run.npz"
    res = run_json(capsys, "simulate", "--speed-rpm", "4875", "--torque-nm", "56.49", "--duration", "0.02",
                   "--out", str(out))  # fmt: skip
    for ch in ("dte", "pinion_x", "pinion_y", "gear_x", "gear_y", "pinion_bearing_fx", "pinion_bearing_fy",
               "gear_bearing_fx", "gear_bearing_fy"):  # fmt: skip
        s = res["channels"][ch]
        assert set(s) >= {"mean", "rms", "harmonics"}
        assert len(s["harmonics"]) == 5
    assert res["channels"]["dte"]["mean"] > 0
    data = np.load(out)
    meta = json.loads(str(data["metadata"]))
    assert meta["units"]["dte"] == "m"
    assert data["dte"].size == res["samples"] == 1024
    assert data["dte"].mean() == pytest.approx(res["channels"]["dte"]["mean"])


def test_simulate_sdof_no_friction_csv(capsys, tmp_path):
    out = tmp_path / "run.csv"
    res = run_json(capsys, "simulate", "--example", "example_ii_a", "--model", "sdof", "--friction", "none",
                   "--duration", "0.01", "--out", str(out))  # fmt: skip
    assert res["model"] == "sdof"
    assert res["channels"]["pinion_y"]["rms"] == 0.0
    with open(out) as fh:
        rows = list(csv.reader(fh))
    assert rows[0][0] == "time_s"
    assert "dte_m" in rows[0]
    assert len(rows) == 513


def test_simulate_constant_mu_and_rest_start(capsys):
    res = run_json(capsys, "simulate", "--example", "example_i", "--mu", "0.2", "--initial", "rest",
                   "--duration", "0.05")  # fmt: skip
    assert res["friction_law"] == "constant"
    assert res["mu_mean"] == 0.2


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["simulate", "--speed-rpm", "-5"], "positive"),
        (["simulate", "--torque-nm", "nan"], "finite"),
        (["simulate", "--friction", "stribeck"], "invalid choice"),
        (["simulate", "--torque-nm", "-3"], "torque"),
        (["simulate", "--mu", "0.1", "--friction", "benedict-kelley"], "--mu"),
        (["simulate", "--duration", "0.01", "--out", "x.txt"], ".npz or .csv"),
        (["info", "--config", "/nonexistent.yaml"], "cannot read configuration"),
        (["simulate", "--example", "example_i", "--sample-rate", "2000"], "Nyquist"),
    ],
)
def test_errors(capsys, args, fragment):
    try:
        code = main(args)
    except SystemExit as exc:  # argparse rejects the value itself
        code = exc.code
    assert code == 2
    assert fragment in capsys.readouterr().err


def test_entry_point_and_module_form():
    out = subprocess.run([sys.executable, "-m", "geardyn_ros", "info", "--json"], capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert json.loads(out.stdout)["name"] == "example_ii_b"
