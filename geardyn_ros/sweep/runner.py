"""One sweep point, run offline: configuration in, (index row, output files) out.

This is what a Dask worker executes; it imports the physics only (and the bag writer when the
point asks for a bag), and returns its files as bytes, so workers need no shared filesystem
with the client. Every failure of the point is caught and returned as its row's status.
"""

from __future__ import annotations

import io
import json
import math
import os
import tempfile
import time
import traceback
import zipfile
from pathlib import Path

import numpy as np

from .. import __version__, cm
from ..core import ConfigError, DivergenceError, GearSystem, OperatingCondition, parse_config
from ..core.analysis import mesh_harmonics
from ..core.channels import channel
from ..engine import Collector, Constant, Engine, ProfileSource, block_count
from .spec import Outputs, RunPoint, SweepRun

__all__ = ["dataset_channels", "feature_channels", "run_point"]


def feature_channels(block) -> list[str]:
    """The channels summarised in the index (the registry's ``feature`` channels of the block)."""
    return [c for c in block.channels if channel(c).feature]


def dataset_channels(block) -> list[str]:
    """The channels kept sample by sample in a run's .npz (the registry's ``dataset`` channels)."""
    return [c for c in block.channels if channel(c).dataset]


def run_point(point: RunPoint, run: SweepRun, outputs: Outputs) -> tuple[dict, dict[str, bytes]]:
    """Run one point. Returns its index row and its files {suffix: bytes} (empty if it failed)."""
    wall0 = time.perf_counter()
    row = {"index": point.index, "run_id": point.run_id, "status": "ok", "error": "", "seed": point.seed,
           "model": point.model, "software_version": __version__, "worker_pid": os.getpid()}  # fmt: skip
    files: dict[str, bytes] = {}
    try:
        if point.error:
            raise ConfigError(point.error)
        run = point.run_settings(run)
        if run.profile is not None:
            row["label_profile_json"] = json.dumps(run.profile)
        cfg = parse_config(point.config, origin=f"run {point.index}")
        system = GearSystem.from_config(cfg)
        op = OperatingCondition.from_config(cfg, kind=point.model)
        row.update(_labels(system, op))
        whole = _simulate(system, op, point, run, outputs, files)
        kept = whole.tail(round(run.discard_s * run.sample_rate_hz))
        row.update(_contact_labels(system, op, kept))
        if outputs.features:
            row.update(_features(kept, outputs.harmonics))
            row.update(_tsa_features(kept, system.geometry.z_p))
        if outputs.npz:
            sampled = {c: kept[c] for c in dataset_channels(kept)}
            files[".npz"] = _npz({"t": kept.times, **sampled})
    except (ConfigError, ValueError) as err:
        row.update(status="invalid", error=str(err))
        files = {}
    except DivergenceError as err:
        row.update(status="failed", error=f"diverged: {err}")
        files = {}
    except Exception as err:
        tb = traceback.format_exception_only(type(err), err)[-1].strip()
        row.update(status="failed", error=tb)
        files = {}
    row["elapsed_s"] = time.perf_counter() - wall0
    return row, files


def _simulate(system, op, point: RunPoint, run: SweepRun, outputs: Outputs, files: dict):
    """The run as one block (and its bag, when asked: the same topics as `geardyn simulate --out`)."""
    settings = run.settings(seed=point.seed, model=point.model)
    samples = block_count(run.duration_s, settings) * settings.block_samples
    profile = run.trajectory(op)
    if profile is None:
        source = Constant(op)
    else:
        profile.check(system, op)
        source = ProfileSource(profile, op, block_seconds=settings.block_seconds)
    engine = Engine(system, settings, source)
    keep = Collector()
    if not outputs.bag:
        engine.run([keep], samples=samples, report_rtf=False)
        return keep.result()
    from ..ros.offline import bag_sink

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.mcap"
        bag = bag_sink(system, settings, path, initial=source.initial,
                       command=f"geardyn sweep (run {point.index})",
                       extra={"sweep_run_id": point.run_id, "duration": samples / settings.sample_rate},
                       created=f"sweep run {point.run_id} (not time-stamped: deterministic)")  # fmt: skip
        engine.run([keep, bag], samples=samples, report_rtf=False)
        files[".mcap"] = path.read_bytes()
    return keep.result()


def _labels(system: GearSystem, op: OperatingCondition) -> dict:
    """Ground-truth labels: the faults in force (the first tooth fault and the first bearing fault in
    columns, all as JSON)."""
    from ..core.bearing_stage import bearing_fault_records
    from ..core.model import gear_faults

    bearing = bearing_fault_records(system.config)
    faults = gear_faults(system.config.gear_errors, op) + bearing
    tooth = [f for f in faults if f["tooth"] >= 0]
    first = tooth[0] if tooth else {"kind": "none", "gear": "", "tooth": -1, "size": 0.0}
    first_b = bearing[0] if bearing else {"kind": "none", "gear": "", "size": 0.0, "depth_m": 0.0}
    e = system.config.gear_errors
    return {
        "label_fault": first["kind"], "label_fault_gear": first["gear"], "label_fault_tooth": first["tooth"],
        "label_fault_size_m": first["size"], "label_faults_json": json.dumps(faults),
        "label_bearing_fault": first_b["kind"], "label_bearing_fault_bearing": first_b["gear"],
        "label_bearing_fault_width_m": first_b["size"], "label_bearing_fault_depth_m": first_b["depth_m"],
        "label_pinion_eccentricity_m": e.pinion_eccentricity_m,
        "label_gear_eccentricity_m": e.gear_eccentricity_m,
        "mesh_frequency_hz": 1.0 / system.geometry.mesh_period(op.speed),
    }  # fmt: skip


def _contact_labels(system: GearSystem, op: OperatingCondition, block) -> dict:
    """The contact state over the kept samples: the model, the backlash, the fractions of time separated
    and on the coast flanks, and the impacts (a flank closing after free flight, counted at the samples)."""
    state = block["contact_state"]
    law = system.contact_law(op)
    closing = (state[:-1] == 0.0) & (state[1:] != 0.0)
    return {
        "label_contact": law, "label_backlash_m": system.backlash if law == "nonlinear" else float("nan"),
        "label_separation_fraction": float(np.mean(state == 0.0)),
        "label_back_contact_fraction": float(np.mean(state < 0.0)), "label_impacts": int(closing.sum()),
    }  # fmt: skip


def _features(block, orders: int) -> dict:
    """Mean, RMS of the alternating part and mesh-harmonic amplitudes of every feature channel."""
    f_m = block.record.mesh_frequency
    names = feature_channels(block)
    X = np.column_stack([block[c] for c in names])
    out = {}
    for name, mean, rms in zip(names, X.mean(axis=0), X.std(axis=0), strict=True):
        out[f"{name}_mean"], out[f"{name}_rms"] = float(mean), float(rms)
    if orders * f_m < block.sample_rate / 2:  # one least-squares fit for all channels
        amps = mesh_harmonics(X, block.sample_rate, f_m, orders)
        for j, name in enumerate(names):
            for k in range(orders):
                out[f"{name}_h{k + 1}"] = float(amps[k, j])
    return out


def _tsa_features(block, teeth: int) -> dict:
    """CM metrics of the time-synchronous average over whole pinion revolutions (edges at the
    nominal shaft angle, as a once-per-rev keyphasor gives them): the residual's RMS and FM4,
    for the DTE and the housing acceleration (NaN with fewer than two revolutions)."""
    out = {}
    rot = block["pinion_rotation_angle"]
    revs = np.arange(math.ceil(rot[0] / (2 * math.pi)), math.floor(rot[-1] / (2 * math.pi)) + 1)
    for name in ("dte", "housing_acceleration"):
        rms = fm4 = float("nan")
        if name in block.channels and revs.size >= 3:
            t = block.times
            edges = np.interp(revs * 2 * math.pi, rot, t)
            res = cm.difference(cm.tsa(t, block[name], edges), teeth)
            rms, fm4 = float(np.std(res)), cm.fm4(res)
        out[f"{name}_tsa_residual_rms"], out[f"{name}_tsa_fm4"] = rms, fm4
    return out


def _npz(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz (np.load reads it) deflated at level 1: ~3x faster than savez_compressed's default."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        for name, a in arrays.items():
            with zf.open(f"{name}.npy", "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.ascontiguousarray(a), allow_pickle=False)
    return buf.getvalue()
