"""``geardyn sweep SPEC --out DIR``: a parameter sweep run offline into a labelled dataset (Dask)."""

from __future__ import annotations

from pathlib import Path

from .base import CliError, Command


def arguments(p) -> None:
    p.add_argument("spec", type=Path, help="the sweep description (YAML)")
    p.add_argument("--out", type=Path, required=True, help="dataset directory (index.parquet, runs/)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="an existing Dask scheduler (tcp://host:8786)")
    p.add_argument("--workers", type=int, help="local cluster size (default: one per core)")
    p.add_argument("--serial", action="store_true", help="a plain loop in this process, no Dask")
    p.add_argument("--limit", type=int, help="run at most this many of the missing runs")
    p.add_argument("--batch", type=int, help="runs per Dask task (default: ~0.5 s of work per task)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> dict:
    from ..sweep import SweepError, load_sweep
    from ..sweep.driver import run_sweep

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


def human(res: dict) -> None:
    print(f"{res['total']} runs: {res['skipped']} already done, {res['ran']} run now ({res['ok']} ok, "
          f"{res['failed']} failed, {res['invalid']} invalid) in {res['wall_s']:.1f} s, "
          f"{res['runs_per_minute']:.1f} runs/min on {res['executor']}; "
          f"index: {res['index']}")  # fmt: skip
    for e in res["errors"]:
        print(f"  {e}")
    return


COMMAND = Command(
    "sweep", "run a parameter sweep offline into a labelled dataset (Dask)", arguments, run, human
)
