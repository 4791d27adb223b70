"""``geardyn bag info`` and ``geardyn bag repair``: inspect and repair MCAP bags."""

from __future__ import annotations

from pathlib import Path

from ..bag import Bag, BagError, repair
from ..core.faults import describe_fault
from ..core.units import rpm_from_rad_per_s
from .base import CliError, Command


def arguments(pb) -> None:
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
    for q in (pbi, pbr):
        q.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def run(args) -> dict:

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


def human(res: dict) -> None:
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


COMMAND = Command("bag", "inspect and repair MCAP bags", arguments, run, human, json_option=False)
