"""``geardyn``: the command-line interface.

Subcommands print human-readable text, or with ``--json`` one JSON object on stdout.
Errors go to stderr as ``geardyn: error: ...`` with exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import shlex
import sys
from pathlib import Path

import numpy as np

from . import __version__
from .core import (
    EXAMPLES,
    Block,
    ConfigError,
    DivergenceError,
    GearSystem,
    OperatingCondition,
    channel_summary,
    eq21_frequencies,
    load_config,
    load_example,
    simulate,
    ste_harmonics,
)
from .core.faults import describe_fault
from .core.units import rad_per_s_from_rpm, rpm_from_rad_per_s

__all__ = ["main"]

DEFAULT_EXAMPLE = "example_ii_b"
SUMMARY_CHANNELS = (
    "dte", "pinion_x", "pinion_y", "gear_x", "gear_y",
    "pinion_bearing_fx", "pinion_bearing_fy", "gear_bearing_fx", "gear_bearing_fy",
    "mesh_normal_force", "mesh_friction_force",
)  # fmt: skip
FRICTION_CHOICES = {"none": "none", "constant": "constant", "benedict-kelley": "benedict_kelley"}


class CliError(Exception):
    pass


def _positive(kind):
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{text!r} must be a positive finite number")
        return v

    return parse


def _finite(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"{text!r} must be finite")
    return v


def _add_source(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--example", choices=EXAMPLES, help=f"built-in example (default {DEFAULT_EXAMPLE})")
    g.add_argument("--config", type=Path, help="gearbox configuration YAML file")


def _add_op(p: argparse.ArgumentParser, *, required: bool = False) -> None:
    p.add_argument("--speed-rpm", type=_positive(float), required=required, help="pinion speed [rpm]")
    p.add_argument("--torque-nm", type=_finite, required=required, help="pinion input torque [N m]")
    p.add_argument("--oil-temp-c", type=_finite, help="oil temperature [degC]")


def _add_rerun(p: argparse.ArgumentParser, default: str | None = None) -> None:
    g = p.add_argument_group("Rerun")
    g.add_argument("--rerun", metavar="TARGET", default=default,
                   help="spawn | connect[:URL] | serve[:HOST:PORT] (web viewer, localhost by default) "
                   "| FILE.rrd")  # fmt: skip
    g.add_argument("--rerun-rate", type=_positive(float), default=1000.0, metavar="HZ",
                   help="decimation buckets per second (default 1000)")  # fmt: skip
    g.add_argument("--rerun-decimation", choices=["minmax", "stride", "none"], default="minmax",
                   help="minmax: min and max of each bucket (default); stride: every N-th; none")  # fmt: skip


def cmd_view(args) -> dict:
    from .bag import BagError
    from .viz.bag_view import view_bag

    target = str(args.out) if args.out else args.rerun
    if args.out and args.out.suffix != ".rrd":
        raise CliError(f"--out {args.out}: the file must end in .rrd")
    try:
        res = view_bag(args.bag, target, _rerun_settings(args))
    except BagError as err:
        raise CliError(str(err)) from None
    except ValueError as err:
        raise CliError(str(err)) from None
    res.pop("server", None)
    return {"view": [str(b) for b in args.bag], **res}


def _system(args) -> GearSystem:
    cfg = load_config(args.config) if args.config else load_example(args.example or DEFAULT_EXAMPLE)
    return GearSystem.from_config(cfg)


def _op(args, system: GearSystem, **extra) -> OperatingCondition:
    d = system.config.operating_point
    speed = rad_per_s_from_rpm(args.speed_rpm) if args.speed_rpm else d.pinion_speed_rad_per_s
    torque = args.torque_nm if args.torque_nm is not None else d.pinion_torque_n_m
    temp = args.oil_temp_c if args.oil_temp_c is not None else d.oil_temperature_c
    try:
        return OperatingCondition(speed=speed, torque=torque, oil_temp_c=temp, **extra)
    except ValueError as err:
        raise CliError(str(err)) from None


def cmd_info(args) -> dict:
    system = _system(args)
    op = _op(args, system, friction_law="none")
    geo, b = system.geometry, system.bodies
    model = system.model(op)
    table = model.table
    k_m = table.mean_stiffness
    f3 = eq21_frequencies(k_m=k_m, m_e=system.J_e, m_p=b.m_p, m_g=b.m_g, K_px=b.K_px, K_gx=b.K_gx)
    out = {
        "name": system.config.name,
        "speed_rpm": rpm_from_rad_per_s(op.speed),
        "torque_n_m": op.torque,
        "contact_ratio": geo.contact_ratio,
        "base_pitch_m": geo.base_pitch,
        "mesh_period_s": model.mesh_period,
        "mesh_frequency_hz": 1.0 / model.mesh_period,
        **{k: v for k, v in geo.timing(op.speed).items() if k != "t_c"},
        "mean_mesh_stiffness_n_per_m": k_m,
        "natural_frequencies_hz": [float(f) for f in model.natural_frequencies()],
        "rigid_body_modes": 1,
        "natural_frequencies_3dof_hz": [float(f) for f in f3],
        "sdof_natural_frequency_hz": math.sqrt(k_m / system.J_e) / (2 * math.pi),
        "ste_harmonics_m": [float(a) for a in ste_harmonics(table)],
        "ste_mean_m": float(np.mean(table.uniform(1024)[1])),
        "geometry": geo.summary(),
        "bodies": {k: getattr(b, k) for k in ("m_p", "m_g", "J_p", "J_g", "K_px", "K_py", "K_gx", "K_gy")},
        "derived": list(b.derived),
        "notes": list(system.config.notes),
    }
    out["t_b_s"], out["t_p_s"] = out.pop("t_b"), out.pop("t_p")
    return out


def cmd_friction(args) -> dict:
    system = _system(args)
    op = _op(args, system)
    u, mu, xg = system.friction.benedict_kelley(torque=op.torque, speed=op.speed, oil_temp_c=op.oil_temp_c)
    geo = system.geometry
    roll = geo.pinion_roll_angle(u)
    return {
        "name": system.config.name,
        "law": "benedict_kelley",
        "speed_rpm": rpm_from_rad_per_s(op.speed),
        "torque_n_m": op.torque,
        "oil_temp_c": op.oil_temp_c,
        "dynamic_viscosity_pa_s": system.friction.viscosity.dynamic(op.oil_temp_c),
        "mu_mean": system.friction.loaded_mean(mu, xg),
        "mu_cap": system.config.friction.mu_local_max,
        "pitch_roll_angle_rad": geo.L_XP / geo.r_bp,
        "roll_angle_rad": roll[::8].tolist(),
        "mu": np.minimum(mu, system.config.friction.mu_local_max)[::8].tolist(),
        "load_share": xg[::8].tolist(),
    }


def cmd_simulate(args) -> dict:
    if args.from_bag:
        return _simulate_from_bag(args)
    system = _system(args)
    law = FRICTION_CHOICES[args.friction] if args.friction else None
    if args.mu is not None and law not in (None, "constant"):
        raise CliError("--mu sets a constant Coulomb coefficient: use it with --friction constant")
    if args.mu is not None:
        law = "constant"
    op = _op(args, system, friction_law=law, mu=args.mu, kind=args.model)
    ramp = _ramp(args, system, op)
    is_bag = args.out is not None and args.out.suffix.lower() == ".mcap"
    if ramp is not None and not is_bag:
        raise CliError("--ramp-* needs --out FILE.mcap (a ramp is recorded block by block)")
    if not is_bag and (args.split_size or args.split_duration):
        raise CliError("--split-size / --split-duration need --out FILE.mcap")
    viz = _rerun_sink(args, system)
    with _progress_bar(args, system, op) as progress, _closing(viz):
        if is_bag:
            from .ros.offline import Schedule

            run = _run_to_bag(args, system, Schedule(op, ramp=ramp), progress, seed=args.seed,
                              observer=viz and viz.log_block)  # fmt: skip
            res = _summary(system, run.tail, args.initial, out=[str(p) for p in run.paths],
                           duration=run.duration, samples=run.samples)  # fmt: skip
            res["rerun"] = args.rerun
            return res
        block = simulate(system, op, duration=args.duration, sample_rate=args.sample_rate,
                         initial=args.initial, progress=progress)  # fmt: skip
        if viz is not None:
            viz.log_block(block, 0)
    if args.initial != "steady":  # summarise the second half, after the start transient
        half = block.n // 2
        tail = Block(block.t0 + half / block.sample_rate, block.sample_rate,
                     {k: v[half:] for k, v in block.channels.items()}, info=block.info)  # fmt: skip
    else:
        tail = block
    if args.out:
        _write(args.out, block, system, op)
    res = _summary(system, tail, args.initial, out=str(args.out) if args.out else None,
                   duration=block.n / block.sample_rate, samples=block.n)  # fmt: skip
    res["rerun"] = args.rerun
    return res


def _rerun_settings(args):
    from .viz.rerun_sink import RerunSettings

    try:
        return RerunSettings(rate=args.rerun_rate, decimation=args.rerun_decimation)
    except ValueError as err:
        raise CliError(str(err)) from None


def _rerun_sink(args, system: GearSystem):
    """The Rerun sink asked for with --rerun, or None."""
    if not args.rerun:
        return None
    from .viz.rerun_sink import RerunSink, open_recording

    settings = _rerun_settings(args)
    try:
        rec, _ = open_recording(args.rerun, system, recording_id=f"geardyn-{system.config.name}")
    except ValueError as err:
        raise CliError(str(err)) from None
    return RerunSink(system, rec, settings, seed=getattr(args, "seed", 0))


@contextlib.contextmanager
def _closing(sink):
    try:
        yield sink
    finally:
        if sink is not None:
            sink.close()


def _simulate_from_bag(args) -> dict:
    """Run again what a bag recorded: its configuration, settings and operating points."""
    from .bag import Bag, BagError
    from .core import parse_config
    from .ros.offline import Schedule

    if not args.out or args.out.suffix.lower() != ".mcap":
        raise CliError("--from-bag writes a new bag: give --out FILE.mcap")
    for flag in ("example", "config", "speed_rpm", "torque_nm", "oil_temp_c", "friction", "mu"):
        if getattr(args, flag) is not None:
            raise CliError(
                f"--from-bag takes the configuration and operating points from the bag, "
                f"not --{flag.replace('_', '-')}"
            )
    try:
        info = Bag(args.from_bag).info()
    except BagError as err:
        raise CliError(str(err)) from None
    run = info.geardyn()
    if run is None:
        raise CliError(f"{args.from_bag}: the bag has no geardyn metadata (not recorded by geardyn)")
    system = GearSystem.from_config(parse_config(run["configuration"]))
    st = run["settings"]
    op = OperatingCondition.from_dict(run["operating_point"])
    history = run.get("operating_points") or []
    if run.get("operating_points_truncated"):
        raise CliError(
            f"{args.from_bag}: the recorded operating-point history was truncated; cannot re-run it"
        )
    state = [t for name, t in info.topics.items() if name.endswith("/state")]
    blocks = state[0].count if state else 0
    n = max(1, round(st["block_duration"] * st["sample_rate"]))
    duration = blocks * n / st["sample_rate"] if blocks else st.get("duration") or args.duration
    ramp = None
    if st.get("ramp"):
        from .ros.offline import Ramp

        ramp = Ramp(**st["ramp"])
    args.sample_rate, args.block_duration = st["sample_rate"], st["block_duration"]
    args.initial, args.duration = st.get("initial", "steady"), duration
    args.decimated_rate, args.tach_pulses_per_rev = st["decimated_rate"], st["tach_pulses_per_rev"]
    args.tach_duty, args.frame_id = st["tach_duty"], st["frame_id"]
    with _progress_bar(args, system, op) as progress:
        result = _run_to_bag(args, system, Schedule(op, ramp=ramp, history=history), progress,
                             seed=int(run.get("seed", 0)))  # fmt: skip
    res = _summary(system, result.tail, args.initial, out=[str(p) for p in result.paths],
                   duration=result.duration, samples=result.samples)  # fmt: skip
    res["from_bag"] = str(args.from_bag)
    return res


def _ramp(args, system: GearSystem, op: OperatingCondition):
    if args.ramp_torque_to is None and args.ramp_speed_rpm_to is None:
        if args.ramp_start is not None or args.ramp_end is not None:
            raise CliError("--ramp-start / --ramp-end need --ramp-torque-to or --ramp-speed-rpm-to")
        return None
    from .ros.offline import Ramp

    start = 0.0 if args.ramp_start is None else args.ramp_start
    end = args.duration if args.ramp_end is None else args.ramp_end
    speed = rad_per_s_from_rpm(args.ramp_speed_rpm_to) if args.ramp_speed_rpm_to is not None else None
    try:
        ramp = Ramp(start=start, end=end, speed=speed, torque=args.ramp_torque_to)
        # the final operating point must itself be valid (positive speed, torque >= 0 ...)
        final = {"speed": speed, "torque": args.ramp_torque_to}
        dataclasses.replace(op, **{k: v for k, v in final.items() if v is not None})
    except ValueError as err:
        raise CliError(f"--ramp: {err}") from None
    return ramp


def _run_to_bag(args, system: GearSystem, schedule, progress, seed: int = 0, observer=None):
    from .bag import BagError
    from .ros.offline import simulate_to_bag
    from .ros.outputs import OutputSettings

    outputs = OutputSettings(
        frame_id=args.frame_id,
        decimated_rate=args.decimated_rate,
        tach_pulses_per_rev=args.tach_pulses_per_rev,
        tach_duty=args.tach_duty,
    )
    if not 0 < outputs.decimated_rate <= args.sample_rate:
        raise CliError(f"--decimated-rate {outputs.decimated_rate!r}: allowed 0 < rate <= --sample-rate")
    if not 0 < outputs.tach_duty < 1:
        raise CliError(f"--tach-duty {outputs.tach_duty!r}: allowed 0 < duty < 1")
    try:
        return simulate_to_bag(
            system,
            schedule,
            out=args.out,
            duration=args.duration,
            sample_rate=args.sample_rate,
            block_duration=args.block_duration,
            initial=args.initial,
            outputs=outputs,
            compression=args.compression,
            split_size=round(args.split_size * 1e6) if args.split_size else None,
            split_duration=args.split_duration,
            seed=seed,
            command=shlex.join(["geardyn", *args.argv]),
            progress=progress,
            observer=observer,
        )
    except BagError as err:
        raise CliError(str(err)) from None


@contextlib.contextmanager
def _progress_bar(args, system: GearSystem, op: OperatingCondition):
    total = round(args.duration * args.sample_rate)
    bar = None
    if sys.stderr.isatty() and args.duration * system.geometry.mesh_frequency(op.speed) > 2e4:
        from tqdm import tqdm

        bar = tqdm(total=total, unit="sample", unit_scale=True, file=sys.stderr)

    def progress(done: int, total: int) -> None:
        if bar is not None:
            bar.total = total
            bar.update(done - bar.n)

    try:
        yield progress
    finally:
        if bar is not None:
            bar.close()


def _summary(system: GearSystem, tail, initial: str, *, out, duration: float, samples: int) -> dict:
    """The run's description and a summary of the channels over ``tail``."""
    info = tail.info
    return {
        "name": system.config.name,
        "model": info["model"],
        "speed_rpm": rpm_from_rad_per_s(info["speed"]),
        "torque_n_m": info["torque"],
        "oil_temp_c": info["oil_temp_c"],
        "friction_law": info["friction_law"],
        "mu_mean": info["mu_mean"],
        "mesh_frequency_hz": info["mesh_frequency"],
        "duration_s": duration,
        "sample_rate_hz": tail.sample_rate,
        "samples": samples,
        "initial": initial,
        "out": out,
        "channels": channel_summary(tail, info["mesh_frequency"], SUMMARY_CHANNELS),
    }


def _write(path: Path, block, system: GearSystem, op: OperatingCondition) -> None:
    meta = {
        "software": f"geardyn_ros {__version__}", "config": system.config.name,
        "speed_rad_per_s": op.speed, "torque_n_m": op.torque, "oil_temp_c": op.oil_temp_c,
        "model": op.kind, "friction_law": block.info["friction_law"], "mu_mean": block.info["mu_mean"],
        "t0_s": block.t0, "sample_rate_hz": block.sample_rate, "units": block.units(),
        "configuration": system.config.model_dump(mode="json"),
    }  # fmt: skip
    suffix = path.suffix.lower()
    if suffix == ".npz":
        np.savez_compressed(path, time=block.times, metadata=json.dumps(meta), **block.channels)
    elif suffix == ".csv":
        names = list(block.channels)
        units = block.units()
        header = ",".join(["time_s"] + [f"{n}_{units[n]}".replace("/", "_per_") for n in names])
        data = np.column_stack([block.times] + [block.channels[n] for n in names])
        np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.10g")
    else:
        raise CliError(f"--out {path}: the file must end in .npz or .csv")


def cmd_sweep(args) -> dict:
    from .sweep import SweepError, load_sweep
    from .sweep.driver import run_sweep

    if args.scheduler and (args.workers or args.serial):
        raise CliError("--scheduler runs on the given cluster: drop --workers / --serial")
    if args.workers is not None and args.workers < 1:
        raise CliError(f"--workers {args.workers}: allowed >= 1")
    if args.batch is not None and args.batch < 1:
        raise CliError(f"--batch {args.batch}: allowed >= 1")
    try:
        spec = load_sweep(args.spec)
    except SweepError as err:
        raise CliError(str(err)) from None
    res = run_sweep(spec, args.out, scheduler=args.scheduler, workers=args.workers, serial=args.serial,
                    progress=not args.no_progress and not args.json, limit=args.limit,
                    batch=args.batch)  # fmt: skip
    out = res.as_dict()
    if res.interrupted:
        raise KeyboardInterrupt
    return out


def cmd_bag(args) -> dict:
    from .bag import Bag, BagError, repair

    if args.bag_command == "repair":
        out = args.out or args.bag.with_name(args.bag.stem + ".repaired.mcap")
        try:
            scan = repair(args.bag, out, compression=args.compression)
        except BagError as err:
            raise CliError(str(err)) from None
        if scan.chunks == 0 and scan.messages == 0:
            raise CliError(f"{scan.describe()} Nothing to recover; {out} holds no messages.")
        return {
            "bag_command": "repair",
            "source": str(args.bag),
            "out": str(out),
            "problem": scan.error if scan.damaged else None,
            "chunks": scan.chunks,
            "messages": scan.messages,
            "bytes_read": scan.good_bytes,
            "size_bytes": scan.size,
            "skipped_chunks": scan.bad_chunks,
        }
    try:
        info = Bag(args.bag, allow_damaged=args.allow_damaged).info()
    except BagError as err:
        raise CliError(str(err)) from None
    res = {"bag_command": "info", **info.to_json()}
    run = res["geardyn"]
    if run is not None:
        res["reproduce"] = f"geardyn simulate --from-bag {' '.join(map(str, args.bag))} --out rerun.mcap"
    if args.config_out:
        if run is None:
            raise CliError("--config-out: the bag has no embedded geardyn configuration")
        import yaml

        args.config_out.write_text(yaml.safe_dump(run["configuration"], sort_keys=False))
        res["config_out"] = str(args.config_out)
    return res


def _print_bag(res: dict) -> None:
    if res["bag_command"] == "repair":
        if res["problem"]:
            print(f"{res['source']}: {res['problem']}")
        print(f"wrote {res['out']}: {res['chunks']} chunks, {res['messages']} messages recovered "
              f"({res['bytes_read']} of {res['size_bytes']} bytes read)")  # fmt: skip
        for s in res["skipped_chunks"]:
            print(f"  {s}")
        return
    print(f"files:       {', '.join(res['files'])} ({res['size_bytes'] / 1e6:.2f} MB)")
    print(f"profile:     {res['profile'] or '(none)'}, written by {res['library']}")
    if res["start_s"] is not None:
        print(f"duration:    {res['duration_s']:.6f} s ({res['start_s']:.6f} to {res['end_s']:.6f} s)")
    print(f"messages:    {res['message_count']} in {res['chunks']} chunks ({', '.join(res['compression'])})")
    width = max((len(t["name"]) for t in res["topics"]), default=10)
    print("topics:")
    for t in res["topics"]:
        q = t["qos"]
        qos = f"{q['reliability']}/{q['durability']}/depth {q['depth']}" if q else "qos unknown"
        print(f"  {t['name']:<{width}}  {t['type']:<36} {t['count']:>8} msgs {t['rate_hz']:>9.2f} Hz  {qos}")
    run = res["geardyn"]
    if run:
        cfg, st, op = run["configuration"], run["settings"], run["operating_point"]
        print(f"recorded by: {run['software']} ({run['source']}), {run['created']}, seed {run['seed']}")
        print(
            f"model:       {cfg.get('name')} - {op['kind']}, {st['sample_rate']:g} Hz, "
            f"blocks of {st['block_duration']:g} s"
        )
        print(f"start:       {rpm_from_rad_per_s(op['speed']):.1f} rpm, {op['torque']:.3f} N m, "
              f"{op['oil_temp_c']:.1f} degC, friction {op['friction_law'] or 'as configured'}")  # fmt: skip
        for f in run.get("faults") or []:
            print(f"fault:       {describe_fault(f)} (at the start)")
        changes = run.get("operating_points") or []
        if len(changes) > 1:
            print(f"changes:     {len(changes) - 1} operating-point changes recorded")
        print(f"reproduce:   {res['reproduce']}")
    for d in res["damage"]:
        print(f"DAMAGED:     {d}")
    if res.get("config_out"):
        print(f"wrote the embedded configuration to {res['config_out']}")


def _print_human(name: str, res: dict) -> None:
    if name == "bag":
        _print_bag(res)
        return
    if name == "sweep":
        print(f"{res['total']} runs: {res['skipped']} already done, {res['ran']} run now ({res['ok']} ok, "
              f"{res['failed']} failed, {res['invalid']} invalid) in {res['wall_s']:.1f} s, "
              f"{res['runs_per_minute']:.1f} runs/min on {res['executor']}; "
              f"index: {res['index']}")  # fmt: skip
        for e in res["errors"]:
            print(f"  {e}")
        return
    if name == "view":
        print(f"{', '.join(res['view'])}: {res['blocks']} blocks ({res['samples']} samples) "
              f"sent to {res['target']}")  # fmt: skip
        return
    if name == "info":
        print(f"{res['name']}: contact ratio {res['contact_ratio']:.4f}, "
              f"base pitch {res['base_pitch_m'] * 1e3:.4f} mm")  # fmt: skip
        print(f"  at {res['speed_rpm']:.1f} rpm, {res['torque_n_m']:.3f} N m: mesh frequency "
              f"{res['mesh_frequency_hz']:.2f} Hz (t_c {res['mesh_period_s'] * 1e3:.4f} ms)")  # fmt: skip
        print(f"  mean mesh stiffness {res['mean_mesh_stiffness_n_per_m']:.4e} N/m")
        print("  natural frequencies (6-DOF, averaged, Hz): "
              + ", ".join(f"{f:.0f}" for f in res["natural_frequencies_hz"]))  # fmt: skip
        print("  Eq. 21 3-DOF (Hz): " + ", ".join(f"{f:.0f}" for f in res["natural_frequencies_3dof_hz"])
              + f"; SDOF {res['sdof_natural_frequency_hz']:.0f} Hz")  # fmt: skip
        print("  STE mesh harmonics 1-5 (um): " + ", ".join(f"{a * 1e6:.4f}" for a in res["ste_harmonics_m"]))
        for d in res["derived"]:
            print(f"  note: {d}")
    elif name == "friction":
        print(f"{res['name']}: Benedict-Kelley mean mu = {res['mu_mean']:.4f} at {res['speed_rpm']:.0f} rpm, "
              f"{res['torque_n_m']:.2f} N m, {res['oil_temp_c']:.1f} degC "
              f"(oil {res['dynamic_viscosity_pa_s'] * 1e3:.2f} mPa s)")  # fmt: skip
    else:
        print(f"{res['name']} ({res['model']}): {res['duration_s']:.4g} s at {res['sample_rate_hz']:.0f} Hz, "
              f"{res['speed_rpm']:.0f} rpm, {res['torque_n_m']:.2f} N m, friction {res['friction_law']} "
              f"(mu {res['mu_mean']:.4f}), mesh frequency {res['mesh_frequency_hz']:.1f} Hz")  # fmt: skip
        print(f"  {'channel':<22} {'unit':>4} {'mean':>12} {'rms':>12}  harmonics 1..5")
        for ch, s in res["channels"].items():
            h = " ".join(f"{a:.3e}" for a in s["harmonics"])
            print(f"  {ch:<22} {s['unit']:>4} {s['mean']:>12.4e} {s['rms']:>12.4e}  {h}")
        if res["out"]:
            print(f"  wrote {res['out'] if isinstance(res['out'], str) else ', '.join(res['out'])}")
        if res.get("rerun"):
            print(f"  Rerun: {res['rerun']}")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="geardyn", description=__doc__.splitlines()[0])
    p.add_argument("--version", action="version", version=f"geardyn_ros {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("node", help="run the ROS 2 node (then: --ros-args -p name:=value ...)")
    pt = sub.add_parser("topics", help="list the topics of the ROS graph")
    pt.add_argument("--wait", type=_positive(float), default=1.5, help="discovery time [s]")
    pe = sub.add_parser("echo", help="print messages of a topic as JSON lines")
    pe.add_argument("topic")
    pe.add_argument("--count", type=_positive(int), default=1)
    pe.add_argument("--timeout", type=_positive(float), default=10.0)
    pe.add_argument("--full", action="store_true", help="print long arrays in full")
    pi = sub.add_parser("info", help="geometry, timing, stiffness and natural frequencies")
    _add_source(pi)
    _add_op(pi)
    pf = sub.add_parser("friction", help="Benedict-Kelley friction along the path of contact")
    _add_source(pf)
    _add_op(pf)
    ps = sub.add_parser("simulate", help="run the model offline and summarise the steady state")
    _add_source(ps)
    _add_op(ps)
    ps.add_argument("--friction", choices=list(FRICTION_CHOICES), help="friction law (default: configured)")
    ps.add_argument("--mu", type=_finite, help="Coulomb coefficient (implies --friction constant)")
    ps.add_argument("--model", choices=["mdof", "sdof"], default="mdof", help="6-DOF or SDOF torsional")
    ps.add_argument("--duration", type=_positive(float), default=0.1, help="simulated time [s] (default 0.1)")
    ps.add_argument("--sample-rate", type=_positive(float), default=51200.0, help="output rate [Hz]")
    ps.add_argument("--initial", choices=["steady", "static", "rest"], default="steady",
                    help="initial state (default: the periodic steady state)")  # fmt: skip
    ps.add_argument("--out", type=Path,
                    help="write every channel to FILE.npz or FILE.csv, or the node's topics "
                    "to FILE.mcap")  # fmt: skip
    g = ps.add_argument_group("bag output (--out FILE.mcap)")
    g.add_argument(
        "--block-duration", type=_positive(float), default=0.01, help="block length [s] (node default)"
    )
    g.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd", help="chunk compression")
    g.add_argument(
        "--split-size", type=_positive(float), metavar="MB", help="start a new file every MB megabytes"
    )
    g.add_argument(
        "--split-duration", type=_positive(float), metavar="S", help="start a new file every S seconds"
    )
    g.add_argument("--frame-id", default="gearbox_loa", help="frame of vector channels")
    g.add_argument(
        "--decimated-rate", type=_positive(float), default=1000.0, help="JointState/Wrench rate [Hz]"
    )
    g.add_argument("--tach-pulses-per-rev", type=_positive(int), default=1, help="tachometer pulses per rev")
    g.add_argument("--tach-duty", type=_positive(float), default=0.1, help="TTL high fraction of a pulse")
    g.add_argument("--seed", type=int, default=0, help="seed of the sensors' noise (same seed, same data)")
    g.add_argument("--ramp-torque-to", type=_finite, metavar="NM", help="ramp the torque linearly to NM")
    g.add_argument("--ramp-speed-rpm-to", type=_positive(float), metavar="RPM", help="ramp the speed to RPM")
    g.add_argument("--ramp-start", type=_finite, metavar="S", help="ramp start [s] (default 0)")
    g.add_argument("--ramp-end", type=_finite, metavar="S", help="ramp end [s] (default: the end of the run)")
    _add_rerun(ps)
    g.add_argument("--from-bag", type=Path, metavar="BAG",
                   help="re-run a recorded bag (configuration, settings, operating points)")  # fmt: skip
    pv = sub.add_parser("view", help="show a recorded bag in Rerun with the default layout")
    pv.add_argument("bag", nargs="+", type=Path, help="an .mcap file, a split bag's parts, or a directory")
    pv.add_argument("--out", type=Path, metavar="FILE.rrd", help="write an .rrd file, no viewer")
    _add_rerun(pv, default="spawn")
    pval = sub.add_parser("validate", help="re-run the paper's studies: a report with figures and checks")
    pval.add_argument("--out", type=Path, default=Path("validation"), help="report directory (./validation)")
    pval.add_argument("--quick", action="store_true", help="a reduced set that runs in a few minutes")
    psw = sub.add_parser("sweep", help="run a parameter sweep offline into a labelled dataset (Dask)")
    psw.add_argument("spec", type=Path, help="the sweep description (YAML)")
    psw.add_argument("--out", type=Path, required=True, help="dataset directory (index.parquet, runs/)")
    psw.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:8786)")
    psw.add_argument("--workers", type=int, help="local cluster size (default: one per core)")
    psw.add_argument("--serial", action="store_true", help="a plain loop in this process, no Dask")
    psw.add_argument("--limit", type=int, help="run at most this many of the missing runs")
    psw.add_argument("--batch", type=int, help="runs per Dask task (default: ~0.5 s of work per task)")
    psw.add_argument("--no-progress", action="store_true", help="no progress bar")
    pb = sub.add_parser("bag", help="inspect and repair MCAP bags")
    bsub = pb.add_subparsers(dest="bag_command", required=True)
    pbi = bsub.add_parser(
        "info", help="topics, types, counts, rates, duration and the embedded configuration"
    )
    pbi.add_argument(
        "bag", nargs="+", type=Path, help="an .mcap file, the parts of a split bag, or a directory"
    )
    pbi.add_argument(
        "--config-out", type=Path, metavar="FILE", help="write the embedded configuration (YAML)"
    )
    pbi.add_argument(
        "--allow-damaged", action="store_true", help="summarise the intact part of a damaged file"
    )
    pbr = bsub.add_parser(
        "repair", help="rewrite the intact chunks of a cut-off or damaged file with an index"
    )
    pbr.add_argument("bag", type=Path)
    pbr.add_argument("-o", "--out", type=Path, help="repaired file (default: NAME.repaired.mcap)")
    pbr.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    from .ros.replay import build_parser as replay_parser

    replay_parser(sub)
    for q in (pi, pf, ps, pbi, pbr, pv, psw):
        q.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["node"]:  # everything after `node` is for ROS (--ros-args ...)
        from .ros.node import main as node_main

        return node_main(["geardyn", *argv[1:]])
    parser = build_parser()
    ros_args: list[str] = []
    if argv[:1] == ["replay"] and "--ros-args" in argv:
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    args = parser.parse_args(argv)
    args.argv = argv
    if args.command == "replay":
        from .ros.replay import run

        return run(args, ros_args)
    if args.command == "validate":
        from .validate import run as validate

        report = validate(args.out, quick=args.quick)
        n = report.counts
        print(f"geardyn validate: {n['pass']} pass, {n['differs']} differ (known), {n['fail']} fail; "
              f"report in {args.out / 'report.md'}")  # fmt: skip
        return 1 if report.failed else 0
    if args.command in ("topics", "echo"):
        from .ros import tools

        if args.command == "topics":
            return tools.topics(args.wait)
        return tools.echo(args.topic, count=args.count, timeout=args.timeout, full=args.full)
    handlers = {"info": cmd_info, "friction": cmd_friction, "simulate": cmd_simulate, "bag": cmd_bag,
                "view": cmd_view, "sweep": cmd_sweep}  # fmt: skip
    try:
        res = handlers[args.command](args)
    except (ConfigError, CliError, DivergenceError, ValueError, RuntimeError) as err:  # e.g. no viewer
        print(f"geardyn: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("geardyn: interrupted", file=sys.stderr)
        return 130
    if args.json:
        json.dump(res, sys.stdout)
        sys.stdout.write("\n")
    else:
        _print_human(args.command, res)
    return 0


if __name__ == "__main__":
    sys.exit(main())
