"""Run a sweep: skip what is done, run the rest on Dask (a local cluster by default, or the
user's scheduler) or in a plain loop, keep one file per run and a Parquet index.

Layout of ``--out DIR``::

    DIR/index.parquet        one row per run: parameters, labels, features, file, status, version
    DIR/sweep.json           the spec and its expanded axes (what produced the index)
    DIR/runs/run_00012_<id>.npz | .mcap   the run's data
    DIR/runs/run_00012_<id>.json          the run's row, written last: the run is done

A run's id hashes everything that determines its data, so rerunning the same command finds the
finished runs (row ``ok`` and its files present) and runs only the others, failed ones
included. Rows are written as runs finish; an interrupt (Ctrl-C, SIGTERM) cancels what is in
flight and keeps what finished.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from .runner import run_point
from .spec import RunPoint, SweepError, SweepSpec

__all__ = ["SweepResult", "read_index", "run_sweep"]

INDEX = "index.parquet"
_LEADING = ("index", "run_id", "status", "error", "file", "files", "seed", "model", "software_version")


@dataclass
class SweepResult:
    out: Path
    total: int
    skipped: int = 0
    ran: int = 0
    ok: int = 0
    failed: int = 0
    invalid: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    startup_s: float = 0.0  # of the Dask cluster and client, within wall_s
    batch: int = 1  # runs per Dask task
    executor: str = ""
    dashboard: str = ""
    errors: list[str] = field(default_factory=list)

    @property
    def runs_per_minute(self) -> float:
        return 60.0 * self.ran / self.wall_s if self.wall_s > 0 else 0.0

    def as_dict(self) -> dict:
        return {k: (str(v) if isinstance(v, Path) else v) for k, v in self.__dict__.items()} | {
            "runs_per_minute": self.runs_per_minute, "index": str(self.out / INDEX)}  # fmt: skip


def _write_atomic(path: Path, data: bytes) -> None:
    """Write through a .part file renamed into place: a reader never sees half a file."""
    tmp = path.with_name(path.name + ".part")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    except BaseException:  # an interrupt mid-write leaves no partial file behind
        tmp.unlink(missing_ok=True)
        raise


def _recorded(runs: Path, p: RunPoint) -> dict | None:
    """The row a point's last attempt left (its sidecar), if any."""
    try:
        return json.loads((runs / f"{p.stem}.json").read_text())
    except (OSError, ValueError):
        return None


def _is_done(runs: Path, row: dict | None) -> bool:
    """The recorded attempt finished ``ok`` and its files are there."""
    return row is not None and row.get("status") == "ok" and all(
        (runs / Path(f).name).exists() for f in row.get("files", []))  # fmt: skip


def _save(out: Path, p: RunPoint, row: dict, files: dict[str, bytes]) -> dict:
    runs = out / "runs"
    names = []
    for suffix, data in sorted(files.items()):
        _write_atomic(runs / f"{p.stem}{suffix}", data)
        names.append(f"runs/{p.stem}{suffix}")
    row = {**{f"param.{k}": _scalar(v) for k, v in p.params.items()}, **row, "files": names,
           "file": names[0] if names else ""}  # fmt: skip
    _write_atomic(runs / f"{p.stem}.json", json.dumps(row, sort_keys=True).encode())
    return row


def _scalar(v):
    return v if isinstance(v, bool | int | float | str) or v is None else json.dumps(v, sort_keys=True)


def write_index(out: Path, rows: list[dict]) -> None:
    """index.parquet from the rows (sorted by point index), atomically."""
    import pandas as pd

    df = pd.DataFrame(sorted(rows, key=lambda r: r["index"]))
    first = [c for c in _LEADING if c in df]
    rest = sorted(set(df.columns) - set(first),
                  key=lambda c: (not c.startswith("param."), not c.startswith("label_"), c))  # fmt: skip
    df = df[first + rest]
    if "files" in df:
        df["files"] = df["files"].map(lambda f: ",".join(f) if isinstance(f, list) else f)
    tmp = out / (INDEX + ".part")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, out / INDEX)


def read_index(out: str | Path):
    """The sweep's index as a pandas DataFrame."""
    import pandas as pd

    return pd.read_parquet(Path(out) / INDEX)


class _Interrupt(Exception):  # noqa: N818 - a signal, not an error
    pass


def run_sweep(spec: SweepSpec, out: str | Path, *, scheduler: str | None = None, workers: int | None = None,
              serial: bool = False, progress: bool = True, limit: int | None = None,
              batch: int | None = None) -> SweepResult:  # fmt: skip
    """Run every point of ``spec`` not yet done into ``out``. ``limit``: run at most that many
    (the rest stay for a later call). ``batch``: runs per Dask task (default: about 0.5 s of
    work per task, at least 4 tasks per worker)."""
    import pandas  # noqa: F401 - the index's writer, loaded before the clock of the runs starts

    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    for stale in (out / "runs").glob("*.part"):  # from a process that was killed outright
        stale.unlink()
    points = spec.points()
    (out / "sweep.json").write_text(json.dumps({"spec": spec.model_dump(mode="json"),
                                                "axes": spec.axis_values(), "points": len(points)},
                                               indent=1, default=str))  # fmt: skip
    res = SweepResult(out=out, total=len(points))
    rows: dict[int, dict] = {}  # earlier failures stay in the index until retried
    pending = []
    for p in points:
        row = _recorded(out / "runs", p)
        if row is not None:
            rows[p.index] = row
        if not _is_done(out / "runs", row):
            pending.append(p)
    res.skipped = len(points) - len(pending)
    if limit is not None:
        pending = pending[: max(limit, 0)]
    bar = _progress(len(points), res.skipped, progress)
    last_write = [time.monotonic()]

    def finished(p: RunPoint, row: dict, files: dict) -> None:
        rows[p.index] = _save(out, p, row, files)
        res.ran += 1
        status = row["status"]
        setattr(res, status, getattr(res, status) + 1)
        if status != "ok":
            one_line = " ".join(row["error"].split())
            res.errors.append(f"run {p.index} ({p.stem}): {status}: {one_line}")
            bar.write(f"run {p.index} {status}: {one_line[:300]}")
        bar.update(1)
        bar.set_postfix(failed=res.failed + res.invalid, refresh=False)
        if time.monotonic() - last_write[0] > 2.0:
            write_index(out, list(rows.values()))
            last_write[0] = time.monotonic()

    wall0 = time.perf_counter()
    previous = signal.getsignal(signal.SIGTERM)

    def on_term(signum, frame):
        raise _Interrupt

    in_main = threading.current_thread() is threading.main_thread()
    if in_main:  # signal handlers can only be set from the main thread
        signal.signal(signal.SIGTERM, on_term)
    try:
        if serial or not pending:
            res.executor = "serial"
            for p in pending:
                finished(p, *run_point(p, spec.run, spec.outputs))
        else:
            _run_dask(spec, pending, finished, res, scheduler=scheduler, workers=workers, bar=bar,
                      batch=batch)  # fmt: skip
    except (KeyboardInterrupt, _Interrupt):
        res.interrupted = True
        bar.write(f"interrupted: {res.ran} run(s) finished this time, the rest run on the next call")
    finally:
        if in_main:
            signal.signal(signal.SIGTERM, previous)
        res.wall_s = time.perf_counter() - wall0
        bar.close()
        if rows:
            write_index(out, list(rows.values()))
    return res


def _run_dask(spec: SweepSpec, pending: list[RunPoint], finished, res: SweepResult, *, scheduler, workers,
              bar, batch: int | None) -> None:  # fmt: skip
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    t0 = time.perf_counter()
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except (OSError, ValueError, TypeError) as err:  # unreachable, or not an address
            raise SweepError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there ({err})") \
                from None
        res.executor = f"dask scheduler {scheduler}"
    else:
        n = workers or os.cpu_count() or 1
        single = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR, env=single)  # fmt: skip
        client = Client(cluster)
        res.executor = f"dask local cluster, {n} worker(s)"
    with contextlib.suppress(Exception):  # load the physics in every worker before the clock of the runs
        client.run(_warm_up)
    res.startup_s = time.perf_counter() - t0
    res.dashboard = client.dashboard_link or ""
    bar.write(f"{res.executor}; dashboard: {res.dashboard or 'not available'}")
    by_key = {}
    try:
        futures = []
        n_workers = len(client.scheduler_info().get("workers", {})) or 1
        size = batch or _batch_size(spec, len(pending), n_workers)
        res.batch = size
        for i in range(0, len(pending), size):
            group = pending[i : i + size]
            key = f"geardyn-runs-{group[0].run_id}-{len(group)}"
            f = client.submit(run_points, group, spec.run, spec.outputs, key=key, pure=False)
            by_key[f.key] = group
            futures.append(f)
        for fut in as_completed(futures):
            group = by_key[fut.key]
            try:
                results = fut.result()
            except Exception as err:  # a lost worker, an unpicklable result: the runs' failure
                error = f"{type(err).__name__}: {err}"
                results = [({"index": p.index, "run_id": p.run_id, "status": "failed", "seed": p.seed,
                             "model": p.model, "error": error, "elapsed_s": 0.0}, {})
                           for p in group]  # fmt: skip
            for p, (row, files) in zip(group, results, strict=True):
                finished(p, row, files)
            fut.release()
    finally:
        with contextlib.suppress(Exception):
            client.cancel(list(by_key))
        client.close()
        if cluster is not None:
            cluster.close()


def run_points(points: list[RunPoint], run, outputs) -> list[tuple[dict, dict[str, bytes]]]:
    """Several points in one task (short runs: the scheduling cost is paid once per task)."""
    return [run_point(p, run, outputs) for p in points]


def _batch_size(spec: SweepSpec, pending: int, workers: int) -> int:
    """Runs per task: about 0.5 s of work each (a run takes ~1/4 of its simulated duration),
    but at least 4 tasks per worker, so the end of the sweep stays balanced."""
    per_run = max(spec.run.duration_s / 4.0, 1e-3)
    return max(1, min(math.ceil(0.5 / per_run), pending // (4 * workers)))


def _warm_up() -> None:
    """One tiny run in a worker process: imports, compiled kernels and first-call costs are paid
    before the sweep's runs (and their clock) start."""
    from .spec import parse_sweep

    tiny = parse_sweep({"axes": {"seed": [0]}, "run": {"duration_s": 0.02}, "outputs": {"npz": True}})
    run_point(tiny.points()[0], tiny.run, tiny.outputs)


class _NoBar:
    def update(self, n):
        pass

    def set_postfix(self, **kw):
        pass

    def write(self, text):
        print(text, file=sys.stderr)

    def close(self):
        pass


def _progress(total: int, done: int, enabled: bool):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=done, unit="run", desc="sweep", file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1)  # fmt: skip
