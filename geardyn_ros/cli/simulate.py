"""``geardyn simulate``: a run offline, as fast as possible, into any of the sinks.

``--out FILE.mcap`` writes the node's topics (a bag), ``--out FILE.npz|FILE.csv`` every channel
of the run (physics, sensors, bookkeeping), ``--rerun TARGET`` the live view; the run's steady
part is summarised on stdout. ``--from-bag BAG`` re-runs a recorded bag from its embedded
configuration, settings and operating-point history.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import shlex
from pathlib import Path

import numpy as np

from ..core import CHANNELS, GearSystem, OperatingCondition, channel_summary, parse_config
from ..core.config import parse_bearing_faults
from ..core.stepper import MAX_BUILD_THREADS
from ..core.units import rad_per_s_from_rpm, rpm_from_rad_per_s
from ..engine import (
    DECIMATED_RATE_HZ,
    ArraysSink,
    Collector,
    Engine,
    OperatingPointSource,
    Profile,
    ProfileSource,
    Ramp,
    RunSettings,
    Schedule,
    block_count,
    default_build_threads,
)
from ..engine.engine import DEFAULT_BUILD_THREADS_MAX
from .base import (
    CliError,
    Command,
    add_op,
    add_rerun,
    add_source,
    finite,
    op_from,
    positive,
    progress_bar,
    rerun_sink,
    system_from,
)

# the summary covers the physics channels published sample by sample (probes, bearing_forces, mesh)
SUMMARY_CHANNELS = tuple(c.name for c in CHANNELS.values() if c.source == "physics" and c.topic)
FRICTION_CHOICES = {"none": "none", "constant": "constant", "benedict-kelley": "benedict_kelley"}
SUMMARY_SECONDS = 1.0  # the summary covers the last second (at most half the run after a non-steady start)


def arguments(ps) -> None:
    add_source(ps)
    add_op(ps)
    ps.add_argument("--friction", choices=list(FRICTION_CHOICES), help="friction law (default: configured)")
    ps.add_argument("--mu", type=finite, help="Coulomb coefficient (implies --friction constant)")
    ps.add_argument("--model", choices=["mdof", "sdof"], default="mdof", help="6-DOF or SDOF torsional")
    ps.add_argument("--contact", choices=["nonlinear", "linear"],
                    help="nonlinear: unilateral contact with backlash; linear: the paper's LTV model "
                         "(default: the configuration's pair.contact)")  # fmt: skip
    ps.add_argument("--duration", type=positive(float),
                    help="simulated time [s] (default 0.1, or the profile's length)")
    ps.add_argument("--sample-rate", type=positive(float), default=51200.0, help="output rate [Hz]")
    ps.add_argument(
        "--initial",
        choices=["steady", "static", "rest"],
        default="steady",
        help="initial state (default: the periodic steady state)",
    )
    ps.add_argument(
        "--out",
        type=Path,
        help="write every channel to FILE.npz or FILE.csv, or the node's topics to FILE.mcap",
    )
    ps.add_argument(
        "--block-duration", type=positive(float), default=0.01, help="block length [s] (node default)"
    )
    ps.add_argument("--seed", type=int, default=0, help="seed of the sensors' noise (same seed, same data)")
    ps.add_argument("--bearing-faults", metavar="YAML",
                    help="rolling-element bearing defects instead of the configured ones, e.g. '[{kind: "
                         "outer_race, bearing: pinion, width_m: 0.0005}]' (docs/bearings.md)")  # fmt: skip
    ps.add_argument(
        "--decimated-rate", type=positive(float), default=DECIMATED_RATE_HZ,
        help="JointState/Wrench rate [Hz]",
    )
    ps.add_argument(
        "--build-threads", type=_build_threads, metavar="N",
        help="threads that build the discretisations of the operating points ahead while the run steps "
             "(a run-up, a profile; the data do not depend on it) [default: the CPUs beyond one, at most "
             f"{DEFAULT_BUILD_THREADS_MAX}; here {default_build_threads()}]",
    )
    ps.add_argument("--tach-pulses-per-rev", type=positive(int), default=1, help="tachometer pulses per rev")
    ps.add_argument("--tach-duty", type=positive(float), default=0.1, help="TTL high fraction of a pulse")
    g = ps.add_argument_group("bag output (--out FILE.mcap)")
    g.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd", help="chunk compression")
    g.add_argument(
        "--split-size", type=positive(float), metavar="MB", help="start a new file every MB megabytes"
    )
    g.add_argument(
        "--split-duration", type=positive(float), metavar="S", help="start a new file every S seconds"
    )
    g.add_argument("--frame-id", default="gearbox_loa", help="frame of vector channels")
    g.add_argument(
        "--from-bag",
        type=Path,
        metavar="BAG",
        help="re-run a recorded bag (configuration, settings, operating points)",
    )
    r = ps.add_argument_group("operating-point ramp")
    r.add_argument("--ramp-torque-to", type=finite, metavar="NM", help="ramp the torque linearly to NM")
    r.add_argument("--ramp-speed-rpm-to", type=positive(float), metavar="RPM", help="ramp the speed to RPM")
    r.add_argument("--ramp-start", type=finite, metavar="S", help="ramp start [s] (default 0)")
    r.add_argument("--ramp-end", type=finite, metavar="S", help="ramp end [s] (default: the end of the run)")
    pr = ps.add_argument_group("operating-point profile (docs/operating-points.md)")
    trajectory = pr.add_mutually_exclusive_group()
    trajectory.add_argument("--profile", type=Path, metavar="FILE",
                            help="a CSV or YAML table of time_s, speed_rad_per_s or speed_rpm, torque_n_m "
                            "[, oil_temperature_c]")
    trajectory.add_argument("--run-up", type=_ramp_spec, metavar="RPM0:RPM1:S",
                            help="the speed from RPM0 to RPM1 in S seconds at the torque, then held")
    trajectory.add_argument("--coast-down", type=_ramp_spec, metavar="RPM0:RPM1:S",
                            help="the speed from RPM0 down to RPM1 in S seconds at the torque, then held")
    add_rerun(ps)


def _ramp_spec(text: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(x) for x in text.split(":"))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) and v > 0 for v in values):
        raise argparse.ArgumentTypeError(f"{text!r}: give RPM0:RPM1:SECONDS, three positive numbers")
    return values


def _profile(args, system: GearSystem, op: OperatingCondition) -> Profile | None:
    """The trajectory asked for with --profile, --run-up or --coast-down (checked against the model)."""
    if args.profile is None and args.run_up is None and args.coast_down is None:
        return None
    if args.ramp_torque_to is not None or args.ramp_speed_rpm_to is not None:
        raise CliError("--profile / --run-up / --coast-down replace --ramp-*: give one of them")
    if args.profile is not None:
        profile = Profile.from_file(args.profile)
    else:
        rpm0, rpm1, seconds = args.run_up or args.coast_down
        kind = "run-up" if args.run_up else "coast-down"
        if (rpm1 > rpm0) != (kind == "run-up"):
            raise CliError(f"--{kind} {rpm0:g}:{rpm1:g}:{seconds:g}: a {kind} goes "
                           f"{'up' if kind == 'run-up' else 'down'} in speed")  # fmt: skip
        w0, w1 = rad_per_s_from_rpm(rpm0), rad_per_s_from_rpm(rpm1)
        profile = Profile.ramp(w0, w1, seconds, op.torque, kind=kind)
    profile.check(system, op)
    return profile


def _build_threads(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= n <= MAX_BUILD_THREADS:
        raise argparse.ArgumentTypeError(f"{n} is not allowed; allowed: 0 to {MAX_BUILD_THREADS}")
    return n


def run(args) -> dict:
    if args.from_bag:
        return _from_bag(args)
    system = system_from(args)
    if args.bearing_faults is not None:
        faults = parse_bearing_faults(args.bearing_faults, system.config, "--bearing-faults")
        bearings = system.config.bearings.model_copy(update={"faults": faults})
        system = GearSystem.from_config(system.config.model_copy(update={"bearings": bearings}))
    law = FRICTION_CHOICES[args.friction] if args.friction else None
    if args.mu is not None and law not in (None, "constant"):
        raise CliError("--mu sets a constant Coulomb coefficient: use it with --friction constant")
    if args.mu is not None:
        law = "constant"
    op = op_from(args, system, friction_law=law, mu=args.mu, kind=args.model, contact=args.contact)
    settings = RunSettings.make(
        origin="command line",
        sample_rate=args.sample_rate,
        block_duration=args.block_duration,
        decimated_rate=args.decimated_rate,
        tach_pulses_per_rev=args.tach_pulses_per_rev,
        tach_duty=args.tach_duty,
        seed=args.seed,
        model=args.model,
        initial=args.initial,
    )
    profile = _profile(args, system, op)
    if args.duration is None:
        args.duration = profile.end if profile is not None and profile.end > 0 else 0.1
    if profile is not None:
        source = ProfileSource(profile, op, block_seconds=settings.block_seconds)
        return _run(args, system, settings, source, profile=profile)
    ramp = _ramp(args, op)
    return _run(args, system, settings, Schedule(op, ramp=ramp), ramp=ramp)


def _run(args, system: GearSystem, settings: RunSettings, source: OperatingPointSource, *,
         ramp: Ramp | None = None, profile: Profile | None = None) -> dict:  # fmt: skip
    """The one offline run: engine -> (bag | npz/csv) + Rerun + the summary's tail."""
    out: Path | None = args.out
    suffix = out.suffix.lower() if out else ""
    if suffix not in ("", ".mcap", ".npz", ".csv"):
        raise CliError(f"--out {out}: the file must end in .mcap, .npz or .csv")
    if suffix != ".mcap" and (args.split_size or args.split_duration):
        raise CliError("--split-size / --split-duration need --out FILE.mcap")
    blocks = block_count(args.duration, settings)
    # a bag holds whole blocks; arrays exactly the duration asked for
    samples = (
        blocks * settings.block_samples
        if suffix == ".mcap"
        else max(1, round(args.duration * settings.sample_rate))
    )
    window = max(1, round(SUMMARY_SECONDS / settings.block_seconds))
    if settings.initial != "steady":
        window = min(window, max(1, blocks // 2))
    tail = Collector(keep=window)
    sinks: list = [tail]
    bag = None
    if suffix == ".mcap":
        from ..ros.offline import bag_sink

        bag = bag_sink(
            system,
            settings,
            out,
            initial=source.initial,
            frame_id=args.frame_id,
            compression=args.compression,
            split_size=round(args.split_size * 1e6) if args.split_size else None,
            split_duration=args.split_duration,
            command=shlex.join(["geardyn", *args.argv]),
            ramp=ramp,
            extra={"duration": samples / settings.sample_rate,
                   **({"profile": profile.as_dict()} if profile is not None else {})},
            process=True,
        )
        sinks.append(bag)
    elif suffix:
        sinks.append(ArraysSink(out))
    viz = rerun_sink(args, system)
    if viz is not None:
        sinks.append(viz)
    threads = default_build_threads() if args.build_threads is None else args.build_threads
    engine = Engine(system, settings, source, build_threads=threads)
    with progress_bar(
        samples / settings.sample_rate, system.geometry.mesh_frequency(source.initial.speed)
    ) as progress:
        engine.run(sinks, samples=samples, progress=progress)
    written = [str(p) for p in bag.paths] if bag else str(out) if out else None
    res = _summary(
        system, tail.result(), settings, out=written, duration=samples / settings.sample_rate, samples=samples
    )
    res["rerun"] = args.rerun
    return res


def _from_bag(args) -> dict:
    """Run again what a bag recorded: its configuration, settings and operating points."""
    from ..bag import Bag, BagError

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
    run_meta = info.geardyn()
    if run_meta is None:
        raise CliError(f"{args.from_bag}: the bag has no geardyn metadata (not recorded by geardyn)")
    if run_meta.get("operating_points_truncated"):
        raise CliError(
            f"{args.from_bag}: the recorded operating-point history was truncated; cannot re-run it"
        )
    system = GearSystem.from_config(parse_config(run_meta["configuration"]))
    st = run_meta["settings"]
    op = OperatingCondition.from_dict(run_meta["operating_point"])
    settings = RunSettings.make(
        origin=f"{args.from_bag} settings",
        sample_rate=st["sample_rate"],
        block_duration=st["block_duration"],
        decimated_rate=st["decimated_rate"],
        tach_pulses_per_rev=st["tach_pulses_per_rev"],
        tach_duty=st["tach_duty"],
        seed=int(run_meta.get("seed", 0)),
        model=op.kind,
        initial=st.get("initial", "steady"),
    )
    state = [t for name, t in info.topics.items() if name.endswith("/state")]
    blocks = state[0].count if state else 0
    args.duration = blocks * settings.block_seconds if blocks else st.get("duration") or args.duration
    args.frame_id = st["frame_id"]
    ramp = Ramp(**st["ramp"]) if st.get("ramp") else None
    source = Schedule(op, ramp=ramp, history=run_meta.get("operating_points") or [])
    res = _run(args, system, settings, source, ramp=ramp)
    res["from_bag"] = str(args.from_bag)
    return res


def _ramp(args, op: OperatingCondition) -> Ramp | None:
    if args.ramp_torque_to is None and args.ramp_speed_rpm_to is None:
        if args.ramp_start is not None or args.ramp_end is not None:
            raise CliError("--ramp-start / --ramp-end need --ramp-torque-to or --ramp-speed-rpm-to")
        return None
    if args.out is None or args.out.suffix.lower() != ".mcap":
        raise CliError("--ramp-* needs --out FILE.mcap (a ramp is recorded block by block)")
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


def _summary(system: GearSystem, tail, settings: RunSettings, *, out, duration: float, samples: int) -> dict:
    """The run's description and a summary of the channels over ``tail``."""
    rec = tail.record
    return {
        "name": system.config.name,
        "model": rec.model,
        "speed_rpm": rpm_from_rad_per_s(rec.speed),
        "torque_n_m": rec.torque,
        "oil_temp_c": rec.oil_temp_c,
        "friction_law": rec.friction_law,
        "mu_mean": rec.mu_mean,
        "contact": rec.contact,
        "separation_fraction": float(np.mean(tail["contact_state"] == 0.0)),
        "back_contact_fraction": float(np.mean(tail["contact_state"] < 0.0)),
        "mesh_frequency_hz": rec.mesh_frequency,
        "duration_s": duration,
        "sample_rate_hz": tail.sample_rate,
        "samples": samples,
        "initial": settings.initial,
        "out": out,
        "channels": channel_summary(tail, rec.mesh_frequency, SUMMARY_CHANNELS),
    }


def human(res: dict) -> None:
    print(
        f"{res['name']} ({res['model']}): {res['duration_s']:.4g} s at {res['sample_rate_hz']:.0f} Hz, "
        f"{res['speed_rpm']:.0f} rpm, {res['torque_n_m']:.2f} N m, friction {res['friction_law']} "
        f"(mu {res['mu_mean']:.4f}), mesh frequency {res['mesh_frequency_hz']:.1f} Hz, "
        f"contact {res['contact']}"
    )
    if res["separation_fraction"] or res["back_contact_fraction"]:
        print(f"  contact loss: teeth separated {100 * res['separation_fraction']:.1f} % of the time, coast "
              f"flanks in contact {100 * res['back_contact_fraction']:.1f} %")
    print(f"  {'channel':<22} {'unit':>4} {'mean':>12} {'rms':>12}  harmonics 1..5")
    for ch, s in res["channels"].items():
        h = " ".join(f"{a:.3e}" for a in s["harmonics"])
        print(f"  {ch:<22} {s['unit']:>4} {s['mean']:>12.4e} {s['rms']:>12.4e}  {h}")
    if res["out"]:
        print(f"  wrote {res['out'] if isinstance(res['out'], str) else ', '.join(res['out'])}")
    if res.get("rerun"):
        print(f"  Rerun: {res['rerun']}")


COMMAND = Command("simulate", "run the model offline and summarise the steady state", arguments, run, human)
