"""`geardyn sweep` (issue 8): the spec, a local Dask cluster against a plain loop, resuming,
failed points in the index, bags and labels."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from geardyn_ros.cli import main
from geardyn_ros.sweep import SweepError
from geardyn_ros.sweep.driver import read_index, run_sweep
from geardyn_ros.sweep.spec import parse_sweep

SMALL = {
    "name": "small",
    "base": "example_ii_b",
    "set": {"sensors.probes.noise_rms_v": 0.002},
    "axes": {
        "operating_point.pinion_torque_n_m": [30.0, 56.49, 90.0],
        "operating_point.oil_temperature_c": [40.0, 80.0],
        "seed": [0, 1],
    },
    "run": {"duration_s": 0.03},
}
TIMING = ["elapsed_s", "worker_pid"]  # the only columns that depend on the machine


def write_spec(tmp_path, data, name="sweep.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_spec_expands_lists_ranges_and_seeded_draws():
    spec = parse_sweep({
        "axes": {
            "operating_point.pinion_torque_n_m": {"range": [50.0, 100.0], "num": 3},
            "operating_point.oil_temperature_c": {"range": [40.0, 60.0], "step": 10.0},
            "gear_errors.tooth_faults.0.crack_depth_m": {"uniform": [1e-4, 1e-3], "count": 2},
            "seed": {"integers": [0, 1000], "count": 2},
        },
        "set": {"gear_errors.tooth_faults.0": {"kind": "root_crack", "gear": "pinion", "tooth": 3}},
        "random_seed": 5,
    })  # fmt: skip
    axes = spec.axis_values()
    assert axes["operating_point.pinion_torque_n_m"] == [50.0, 75.0, 100.0]
    assert axes["operating_point.oil_temperature_c"] == [40.0, 50.0, 60.0]
    depths = axes["gear_errors.tooth_faults.0.crack_depth_m"]
    assert len(depths) == 2
    assert all(1e-4 <= d <= 1e-3 for d in depths)
    assert parse_sweep(spec.model_dump() | {"source_dir": ""}).axis_values() == axes  # same seed, same draws
    other = parse_sweep({**spec.model_dump(), "random_seed": 6}).axis_values()
    assert other["gear_errors.tooth_faults.0.crack_depth_m"] != depths
    points = spec.points()
    assert len(points) == 3 * 3 * 2 * 2
    assert len({p.run_id for p in points}) == len(points)
    p = points[-1]
    assert p.config["gear_errors"]["tooth_faults"][0] == {"kind": "root_crack", "gear": "pinion", "tooth": 3,
                                                          "crack_depth_m": depths[1]}  # fmt: skip
    assert p.config["operating_point"]["pinion_torque_n_m"] == 100.0
    assert p.seed == axes["seed"][1]
    assert [q.run_id for q in spec.points()] == [q.run_id for q in points]  # stable ids


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"axes": {}}, "axes"),
        ({"axes": {"seed": [0]}, "runs": {}}, "runs: unknown key"),
        ({"axes": {"seed": {"range": [0, 1]}}}, "range needs num"),
        ({"axes": {"seed": {"uniform": [0, 1]}}}, "count"),
        ({"axes": {"seed": {"uniform": [0, 1], "count": 2, "num": 3}}}, "unknown keys"),
        ({"axes": {"seed": []}}, "empty"),
        ({"axes": {"seed": [0]}, "base": "no_such.yaml"}, "not a built-in example"),
        ({"axes": {"seed": [0]}, "run": {"duration_s": 0.1, "discard_s": 0.2}}, "discard_s"),
        ({"axes": {"seed": [0]}, "outputs": {"npz": False, "features": False}}, "at least one"),
    ],
)
def test_bad_specs_are_named(data, message):
    with pytest.raises(SweepError, match=message):
        parse_sweep(data)


@pytest.fixture(scope="module")
def serial_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    res = run_sweep(parse_sweep(SMALL), out, serial=True, progress=False)
    return out, res


def test_small_sweep_index_and_files(serial_run):
    out, res = serial_run
    assert (res.total, res.ran, res.ok, res.failed, res.invalid) == (12, 12, 12, 0, 0)
    df = read_index(out)
    assert len(df) == 12
    assert list(df["index"]) == list(range(12))
    assert set(df["status"]) == {"ok"}
    assert list(df["param.operating_point.pinion_torque_n_m"]) == [30.0] * 4 + [56.49] * 4 + [90.0] * 4
    assert list(df["param.seed"]) == [0, 1] * 6
    assert set(df["software_version"]) == {__import__("geardyn_ros").__version__}
    assert set(df["label_fault"]) == {"none"}
    for _, row in df.iterrows():
        data = np.load(out / row["file"])
        assert data["dte"].size == round(0.03 * 51200)
        assert row["dte_rms"] == pytest.approx(float(np.std(data["dte"])), rel=1e-12)
    # the mesh force grows with the torque; the probe noise differs between seeds, not the physics
    assert np.all(np.diff(df.groupby("param.operating_point.pinion_torque_n_m")["pinion_bearing_fx_mean"].mean()) > 0)
    a, b = df.iloc[0], df.iloc[1]
    assert a["dte_rms"] == b["dte_rms"]
    assert a["pinion_x_probe_rms"] != b["pinion_x_probe_rms"]


def test_local_cluster_of_two_workers_equals_the_serial_run(serial_run, tmp_path):
    out, _ = serial_run
    res = run_sweep(parse_sweep(SMALL), tmp_path, workers=2, progress=False)
    assert res.executor == "dask local cluster, 2 worker(s)"
    assert res.dashboard.startswith("http://")
    assert (res.ran, res.ok) == (12, 12)
    serial, dask = read_index(out), read_index(tmp_path)
    assert serial.drop(columns=TIMING).equals(dask.drop(columns=TIMING))
    assert dask["worker_pid"].nunique() == 2  # both workers took runs
    for f in serial["file"]:
        a, b = np.load(out / f), np.load(tmp_path / f)
        assert a.files == b.files
        assert all(np.array_equal(a[k], b[k]) for k in a.files)


def test_batched_tasks_give_the_same_dataset(serial_run, tmp_path):
    """Several runs per Dask task (short runs): the same index and files as the plain loop."""
    res = run_sweep(parse_sweep(SMALL), tmp_path, workers=2, progress=False, batch=5)
    assert (res.batch, res.ok) == (5, 12)
    assert read_index(serial_run[0]).drop(columns=TIMING).equals(read_index(tmp_path).drop(columns=TIMING))


def test_rerun_skips_finished_runs_and_limit_leaves_the_rest(tmp_path):
    spec = parse_sweep(SMALL)
    first = run_sweep(spec, tmp_path, serial=True, progress=False, limit=5)
    assert (first.ran, first.skipped) == (5, 0)
    assert len(read_index(tmp_path)) == 5
    stamps = {p.name: p.stat().st_mtime_ns for p in (tmp_path / "runs").iterdir()}
    second = run_sweep(spec, tmp_path, serial=True, progress=False)
    assert (second.skipped, second.ran) == (5, 7)
    assert all((tmp_path / "runs" / n).stat().st_mtime_ns == t for n, t in stamps.items())  # untouched
    third = run_sweep(spec, tmp_path, serial=True, progress=False)
    assert (third.skipped, third.ran) == (12, 0)
    assert len(read_index(tmp_path)) == 12


@pytest.mark.parametrize("executor", [["--serial"], ["--workers", "2"]], ids=["serial", "dask"])
def test_interrupted_sweep_finishes_only_the_missing_runs(tmp_path, executor):
    """SIGINT in the middle of `geardyn sweep`: the finished runs are kept, the index is
    written, the cluster is shut down; the same command again runs only the rest."""
    data = {**SMALL, "run": {"duration_s": 1.0}}
    spec = write_spec(tmp_path, data)
    cmd = [sys.executable, "-m", "geardyn_ros", "sweep", str(spec), "--out", str(tmp_path / "ds"), *executor,
           "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    runs = tmp_path / "ds" / "runs"
    deadline = time.monotonic() + 120

    def finished() -> int:
        return len(list(runs.glob("*.json"))) if runs.exists() else 0

    while finished() < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    done = len(list(runs.glob("*.json")))
    assert 3 <= done < 12
    assert len(read_index(tmp_path / "ds")) == done
    assert not list(runs.glob("*.part"))  # no half-written file is left as a result
    out = subprocess.run([*cmd, "--json"], capture_output=True, text=True, timeout=300, check=True)
    res = json.loads(out.stdout)
    assert (res["skipped"], res["ran"], res["ok"]) == (done, 12 - done, 12 - done)
    assert len(read_index(tmp_path / "ds")) == 12


def test_invalid_point_is_reported_and_the_rest_complete(tmp_path, capsys):
    data = {**SMALL, "axes": {"operating_point.pinion_torque_n_m": [56.49, -5.0], "seed": [0, 1]}}
    spec = write_spec(tmp_path, data)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "ds"), "--serial", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["ok"], res["invalid"]) == (2, 2)
    df = read_index(tmp_path / "ds")
    bad = df[df["status"] == "invalid"]
    assert list(bad["param.operating_point.pinion_torque_n_m"]) == [-5.0, -5.0]
    assert all("operating_point.pinion_torque_n_m = -5.0" in e and "allowed range" in e for e in bad["error"])
    assert set(bad["file"]) == {""}
    # the same command retries the failed points only
    assert main(["sweep", str(spec), "--out", str(tmp_path / "ds"), "--serial", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert (res["skipped"], res["ran"], res["invalid"]) == (2, 2, 2)


def test_bag_output_and_fault_labels(tmp_path):
    from bagtools import decoded

    data = {
        "base": "example_ii_b",
        "set": {"gear_errors.tooth_faults.0": {"kind": "root_crack", "gear": "pinion", "tooth": 3}},
        "axes": {"gear_errors.tooth_faults.0.crack_depth_m": [0.5e-3, 1.5e-3]},
        "run": {"duration_s": 0.05, "discard_s": 0.01},
        "outputs": {"bag": True, "npz": True},
    }
    res = run_sweep(parse_sweep(data), tmp_path, serial=True, progress=False)
    assert res.ok == 2
    df = read_index(tmp_path)
    assert list(df["label_fault"]) == ["root_crack", "root_crack"]
    assert list(df["label_fault_size_m"]) == [0.5e-3, 1.5e-3]
    assert list(df["label_fault_tooth"]) == [3, 3]
    assert all(f.endswith(".mcap") for f in df["file"])  # the bag first, then the .npz
    bag = decoded(tmp_path / df["file"][1])
    assert [f.size for f in bag["/gearbox/truth"][0].faults] == [1.5e-3]
    again = run_sweep(parse_sweep(data), tmp_path / "again", serial=True, progress=False)
    assert again.ok == 2
    for f in df["file"]:  # the same messages (rclpy's CDR leaves alignment padding unset: not the same bytes)
        assert decoded(tmp_path / f, zero_rtf=False) == decoded(tmp_path / "again" / f, zero_rtf=False)
    npz = np.load(tmp_path / df["files"][1].split(",")[1])
    assert npz["t"][0] == pytest.approx(0.01)  # discard_s left out of the features and samples
    assert df["dte_rms"][1] > df["dte_rms"][0]
    # the TSA metrics over whole pinion revolutions (0.04 s kept: 3 revolutions)
    assert df["dte_tsa_residual_rms"][1] > 3 * df["dte_tsa_residual_rms"][0]
    assert np.all(df["dte_tsa_fm4"] > 3.0)


def test_bearing_fault_axis_and_labels(tmp_path):
    """Issue 17: a bearing defect's width as a sweep axis; its labels in the index."""
    data = {
        "base": "example_ii_b",
        "set": {"bearings.faults.0": {"kind": "outer_race", "bearing": "pinion", "depth_m": 1e-4}},
        "axes": {"bearings.faults.0.width_m": [0.1e-3, 0.4e-3]},
        "run": {"duration_s": 0.1, "discard_s": 0.01},
    }
    res = run_sweep(parse_sweep(data), tmp_path, serial=True, progress=False)
    assert res.ok == 2
    df = read_index(tmp_path)
    assert list(df["label_bearing_fault"]) == ["outer_race_defect"] * 2
    assert list(df["label_bearing_fault_bearing"]) == ["pinion"] * 2
    assert list(df["label_bearing_fault_width_m"]) == [0.1e-3, 0.4e-3]
    assert list(df["label_bearing_fault_depth_m"]) == [1e-4, 1e-4]
    assert list(df["label_fault"]) == ["none", "none"]  # no tooth fault
    assert json.loads(df["label_faults_json"][1])[0]["characteristic"] == "bpfo"
    assert df["pinion_bearing_acceleration_rms"][1] > df["pinion_bearing_acceleration_rms"][0]


def test_cli_errors(tmp_path, capsys):
    spec = write_spec(tmp_path, {"axes": {"seed": {"range": [0, 1]}}})
    assert main(["sweep", str(spec), "--out", str(tmp_path / "x")]) == 2
    assert "range needs num" in capsys.readouterr().err
    assert main(["sweep", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "x")]) == 2
    assert "cannot read the sweep" in capsys.readouterr().err
    assert main(["sweep", str(spec), "--out", str(tmp_path), "--scheduler", "tcp://x:1", "--workers", "2"]) == 2
    assert "--scheduler" in capsys.readouterr().err
    good = write_spec(tmp_path, {"axes": {"seed": [0]}, "run": {"duration_s": 0.01}}, "good.yaml")
    assert main(["sweep", str(good), "--out", str(tmp_path / "y"), "--scheduler", "nonsense", "--no-progress"]) == 2
    assert "cannot reach a Dask scheduler" in capsys.readouterr().err


def test_fig18_trend_from_the_sweep_spec(tmp_path):
    """The README's Fig. 18 sweep (coarser): II-B's y_p first mesh harmonic grows with torque."""
    from pathlib import Path

    from geardyn_ros.sweep import load_sweep

    spec = load_sweep(Path(__file__).resolve().parent.parent / "scripts" / "sweeps" / "fig18.yaml")
    assert len(spec.points()) == 34
    coarse = parse_sweep({**spec.model_dump(), "axes": {
        "base": ["example_ii_b"], "operating_point.pinion_torque_n_m": {"range": [56.49241451380835, 101.68634612485503],
                                                                       "num": 3}}})  # fmt: skip
    run_sweep(coarse, tmp_path, serial=True, progress=False)
    df = read_index(tmp_path).sort_values("param.operating_point.pinion_torque_n_m")
    assert np.all(np.diff(df["pinion_y_h1"]) > 0)


@pytest.mark.slow
def test_on_a_user_started_dask_cluster(tmp_path, serial_run):
    """`dask scheduler` + `dask worker` started by the user; `--scheduler ADDRESS` runs there and
    gives the same dataset."""
    bindir = os.path.dirname(sys.executable)
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__LOGGING__DISTRIBUTED": "error"}
    sched = subprocess.Popen([os.path.join(bindir, "dask"), "scheduler", "--host", "127.0.0.1", "--port", "0",
                              "--dashboard-address", ":0", "--scheduler-file", str(sched_file)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)  # fmt: skip
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        worker = subprocess.Popen([os.path.join(bindir, "dask"), "worker", address, "--nworkers", "2",
                                   "--nthreads", "1", "--no-dashboard"],
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)  # fmt: skip
        res = run_sweep(parse_sweep(SMALL), tmp_path / "ds", scheduler=address, progress=False)
        assert res.executor == f"dask scheduler {address}"
        assert res.ok == 12
        serial = read_index(serial_run[0]).drop(columns=TIMING)
        assert serial.equals(read_index(tmp_path / "ds").drop(columns=TIMING))
    finally:
        for p in (worker, sched):
            if p is not None:
                p.send_signal(signal.SIGINT)
        for p in (worker, sched):
            if p is not None:
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()


def test_zip_combines_axes_value_by_value():
    """combine: zip takes the i-th value of every axis together: a Monte Carlo sample of random
    draws, or paired lists; unequal lengths are refused."""
    spec = parse_sweep({
        "combine": "zip",
        "axes": {"operating_point.pinion_torque_n_m": {"uniform": [30.0, 90.0], "count": 6},
                 "operating_point.pinion_speed_rad_per_s": {"log_uniform": [100.0, 600.0], "count": 6},
                 "seed": {"integers": [0, 10**6], "count": 6}},
    })  # fmt: skip
    points = spec.points()
    assert len(points) == 6
    axes = spec.axis_values()
    assert [p.config["operating_point"]["pinion_torque_n_m"] for p in points] == axes["operating_point.pinion_torque_n_m"]
    assert [p.seed for p in points] == axes["seed"]
    with pytest.raises(SweepError, match="one length"):
        parse_sweep({"combine": "zip", "axes": {"seed": [0, 1], "model": ["mdof"]}})
