"""``geardyn view BAG``: a recorded bag in Rerun with the default layout."""

from __future__ import annotations

from pathlib import Path

from .base import CliError, Command, add_rerun, rerun_settings


def arguments(p) -> None:
    p.add_argument("bag", nargs="+", type=Path, help="an .mcap file, a split bag's parts, or a directory")
    p.add_argument("--out", type=Path, metavar="FILE.rrd", help="write an .rrd file, no viewer")
    add_rerun(p, default="spawn")


def run(args) -> dict:
    from ..bag import BagError
    from ..viz.bag_view import view_bag

    target = str(args.out) if args.out else args.rerun
    if args.out and args.out.suffix != ".rrd":
        raise CliError(f"--out {args.out}: the file must end in .rrd")
    try:
        res = view_bag(args.bag, target, rerun_settings(args))
    except (BagError, ValueError) as err:
        raise CliError(str(err)) from None
    res.pop("server", None)
    return {"view": [str(b) for b in args.bag], **res}


def human(res: dict) -> None:
    print(
        f"{', '.join(res['view'])}: {res['blocks']} blocks ({res['samples']} samples) sent to {res['target']}"
    )


COMMAND = Command("view", "show a recorded bag in Rerun with the default layout", arguments, run, human)
