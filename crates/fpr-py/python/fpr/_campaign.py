"""Monte Carlo campaigns: :func:`fpr.campaign` (issue 15 §1).

Each run is an ordinary flight of fpr-sim, flown by :class:`fpr.CampaignRunner` — the
Rust code of ``fpr campaign``: the same dispersion syntax, seeds, draws and row layout
(``crates/fpr-sim/src/dispersion.rs`` and ``campaign.rs`` document them). This module
drives the runs on workers and writes the table with pyarrow.

Streaming and resume: a Parquet file is readable only once its footer is written, so a
campaign killed mid-way would leave nothing readable in one growing file. Each finished
run is therefore written at once as its own one-row file ``OUT.parts/run-NNNNNNNN.parquet``
(written beside and renamed: a kill leaves whole files only); when every run is in, the
rows are written to ``OUT`` in run order and the parts are removed. ``resume=True``
keeps the rows of ``OUT`` and of ``OUT.parts`` (checked to be this campaign's: same
columns, each run's seed and draws) and flies only the missing runs; the table is the
same as an uninterrupted campaign's.

Backends: ``local`` flies the runs on threads of this process (each run releases the
GIL); ``ray`` ships the same :class:`fpr.CampaignRunner` (it pickles) to Ray tasks and
collects their rows with ``ray.wait`` as they finish. A run's row depends on the
campaign's seed and the run's index only, so every backend and every number of workers
gives the same table, bit for bit.
"""

from __future__ import annotations

import os
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

from ._fpr import CampaignRunner

_INTS = ("run", "seed")
_FLAGS = ("diverged", "hit_floor", "left_workspace", "failed")


def _schema(pa: Any, columns: Sequence[str]) -> Any:
    fields = []
    for c in columns:
        if c in _INTS:
            t = pa.uint64()
        elif c == "fpr_version":
            t = pa.string()
        elif c in _FLAGS:
            t = pa.bool_()
        else:
            t = pa.float64()
        fields.append(pa.field(c, t, nullable=c == "mechanism_clearance_min_m"))
    return pa.schema(fields)


def _texts(dispersions: Mapping[str, str] | Sequence[str] | None) -> list[str]:
    if dispersions is None:
        return []
    if isinstance(dispersions, Mapping):
        return [f"{k}={v}" for k, v in dispersions.items()]
    if isinstance(dispersions, str):
        return [dispersions]
    return [str(d) for d in dispersions]


def _check(runner: CampaignRunner, table: Any, where: Path) -> list[tuple]:
    """The rows of ``table`` (read from ``where``), checked to be ``runner``'s."""
    if table.column_names != runner.columns:
        raise ValueError(
            f"{where}: columns {table.column_names} are not this campaign's {runner.columns}"
        )
    ndisp = len(runner.dispersions)
    rows = list(zip(*(table.column(c).to_pylist() for c in table.column_names)))
    for r in rows:
        run, seed = r[0], r[1]
        if run >= runner.runs:
            raise ValueError(f"{where}: run {run}: the campaign has {runner.runs} runs")
        if seed != runner.run_seed(run):
            raise ValueError(
                f"{where}: run {run} has seed {seed}, this campaign gives it {runner.run_seed(run)} (another seed?)"
            )
        draws = list(r[3 : 3 + ndisp])
        if draws != runner.draws(run):
            raise ValueError(
                f"{where}: run {run} has draws {draws}, this campaign draws {runner.draws(run)} (other dispersions?)"
            )
    return rows


def _fly_local(runner: CampaignRunner, missing: Sequence[int], jobs: int) -> Iterator[tuple]:
    """The rows of runs ``missing``, flown on ``jobs`` threads, in the order they finish."""
    if not missing:
        return
    pool = ThreadPoolExecutor(max_workers=max(1, min(jobs, len(missing))))
    try:
        it = iter(missing)
        pending = set()
        for i in it:
            pending.add(pool.submit(runner.run, i))
            if len(pending) >= jobs:
                break
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                yield fut.result()
                nxt = next(it, None)
                if nxt is not None:
                    pending.add(pool.submit(runner.run, nxt))
    finally:
        pool.shutdown(wait=False, cancel_futures=True)


def _ray_run(runner: CampaignRunner, index: int) -> tuple:
    """A Ray task: run ``index`` of ``runner`` (unpickled on the worker), its row."""
    return runner.run(index)


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as e:
        raise ImportError("backend='ray' needs Ray: pip install 'fpr[ray]' (or pip install ray)") from e
    return ray


def _start_ray(ray: Any, address: str | None, ray_init_kwargs: Mapping[str, Any] | None) -> bool:
    """``ray.init(address=address, **ray_init_kwargs)`` unless this process already has
    (then its cluster is used as it is); whether it started Ray."""
    if ray.is_initialized():
        if address is not None or ray_init_kwargs:
            raise ValueError(
                "Ray is already initialised in this process: address= and ray_init_kwargs= apply only "
                "when fpr.campaign starts it (leave them out, or call ray.shutdown() first)"
            )
        return False
    ray.init(address=address, **dict(ray_init_kwargs or {}))
    return True


def _fly_ray(ray: Any, runner: CampaignRunner, missing: Sequence[int], jobs: int | None, started: bool) -> Iterator[tuple]:
    """The rows of runs ``missing``, flown as Ray tasks (at most ``jobs`` at once; default:
    the cluster's CPUs), in the order they finish; shuts Ray down at the end if
    ``started`` (by :func:`_start_ray`)."""
    pending: list = []
    try:
        if jobs is None:
            jobs = max(1, int(ray.cluster_resources().get("CPU", 1)))
        fly = ray.remote(num_cpus=1, max_retries=0)(_ray_run)
        ref = ray.put(runner)
        it = iter(missing)
        for i in it:
            pending.append(fly.remote(ref, i))
            if len(pending) >= jobs:
                break
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for r in finished:
                yield ray.get(r)
                nxt = next(it, None)
                if nxt is not None:
                    pending.append(fly.remote(ref, nxt))
    finally:
        for r in pending:
            try:
                ray.cancel(r)
            except Exception:  # pragma: no cover - best effort on the way out
                pass
        if started:
            ray.shutdown()


def campaign(
    scenario: str | os.PathLike[str],
    runs: int = 100,
    dispersions: Mapping[str, str] | Sequence[str] | None = None,
    seed: int = 1,
    backend: str = "local",
    out: str | os.PathLike[str] = "campaign.parquet",
    *,
    jobs: int | None = None,
    duration: float | None = None,
    resume: bool = False,
    progress: bool | None = None,
    address: str | None = None,
    ray_init_kwargs: Mapping[str, Any] | None = None,
) -> Any:
    """A Monte Carlo campaign of ``runs`` flights of ``scenario``; returns the table
    (a ``pyarrow.Table``, one row per run, in run order) and writes it to ``out`` (Parquet).

    ``dispersions``: ``{"k_t": "normal:0:0.05", "motor_delay": "uniform:0.01:0.03"}`` (or
    a list of ``"NAME=DIST"``), the syntax of ``fpr campaign --dispersion``: robot
    parameters relative on the plant only, scenario parameters absolute. Refused before any
    run flies (:class:`fpr.ParameterError` naming the parameter and value). ``seed``: run
    ``i``'s noise seed and draws come from ``(seed, i)`` only, so the table is the same
    whatever the backend, ``jobs`` or a resume. ``backend="local"``: ``jobs`` threads of
    this process (default: the number of cores; each run releases the GIL).
    ``backend="ray"`` (``pip install 'fpr[ray]'``): each run a Ray task, at most ``jobs``
    at once (default: the cluster's CPUs); ``ray.init(address=address,
    **ray_init_kwargs)`` unless this process has already initialised Ray (then its
    cluster is used as it is, and left running) — a local Ray cluster by default,
    ``address="auto"`` or ``"ray://HOST:10001"`` for a real one (the workers need the
    same fpr, and a scenario file at the same path). ``duration``: flight
    duration of every run, s. ``resume``: keep the rows already in ``out`` and its parts,
    fly the missing runs (without it, an existing ``out`` is refused). ``progress``: a
    line on stderr with runs done, failures and ETA (default: when stderr is a terminal).
    """
    if backend not in ("local", "ray"):
        raise ValueError(f"backend={backend!r}: expected 'local' or 'ray'")
    if backend == "local" and (address is not None or ray_init_kwargs):
        raise ValueError("address= and ray_init_kwargs= are for backend='ray'")
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError("fpr.campaign writes Parquet with pyarrow: pip install pyarrow") from e
    scenario = os.fspath(scenario)
    if backend == "ray" and os.path.isfile(scenario):
        scenario = os.path.abspath(scenario)  # Ray's workers do not run in this directory
    runner = CampaignRunner(scenario, runs, _texts(dispersions), seed, duration)
    ray = _import_ray() if backend == "ray" else None
    if backend == "local" and jobs is None:
        jobs = os.cpu_count() or 1
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs={jobs}: expected at least one worker")
    out = Path(out)
    parts = out.with_name(out.name + ".parts")
    schema = _schema(pa, runner.columns)
    done: dict[int, tuple] = {}
    if out.exists() or parts.exists():
        if not resume:
            raise FileExistsError(f"{out}: exists (resume=True flies only its missing runs, or remove it)")
        if out.exists():
            for r in _check(runner, pq.read_table(out), out):
                done[r[0]] = r
        if parts.exists():
            for f in sorted(parts.iterdir()):
                if f.suffix != ".parquet":
                    f.unlink()  # a part cut by a kill before its rename
                    continue
                for r in _check(runner, pq.read_table(f), f):
                    done[r[0]] = r
    missing = [i for i in range(runs) if i not in done]
    made = not parts.exists()
    parts.mkdir(parents=True, exist_ok=True)
    if backend == "ray" and missing:
        try:
            started = _start_ray(ray, address, ray_init_kwargs)
        except BaseException:
            if made:
                parts.rmdir()
            raise
        rows_in = _fly_ray(ray, runner, missing, jobs, started)
    else:
        rows_in = _fly_local(runner, missing, jobs or 1)
    show = sys.stderr.isatty() if progress is None else progress
    failed = runner.columns.index("failed")
    failures = sum(1 for r in done.values() if r[failed])
    start = time.monotonic()
    flown = 0

    def report() -> None:
        if not show:
            return
        n = len(done)
        el = time.monotonic() - start
        eta = el / flown * (runs - n) if flown else float("nan")
        print(f"\r{n}/{runs} runs, {failures} failed, eta {eta:.0f} s  ", end="", file=sys.stderr, flush=True)

    def write_part(row: tuple) -> None:
        t = pa.Table.from_arrays([pa.array([v], type=f.type) for v, f in zip(row, schema)], schema=schema)
        final = parts / f"run-{row[0]:08d}.parquet"
        tmp = final.with_suffix(".tmp")
        pq.write_table(t, tmp)
        os.replace(tmp, final)

    report()
    try:
        for row in rows_in:
            write_part(row)
            done[row[0]] = row
            flown += 1
            failures += bool(row[failed])
            report()
    finally:
        rows_in.close()
    if show:
        print(file=sys.stderr)
    rows = [done[i] for i in sorted(done)]
    table = pa.Table.from_arrays([pa.array(col, type=f.type) for col, f in zip(zip(*rows), schema)], schema=schema)
    tmp = out.with_name(out.name + ".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, out)
    for f in parts.iterdir():
        f.unlink()
    parts.rmdir()
    return table
