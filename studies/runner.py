"""The study runner: scenarios x methods x sizes x noise levels x trials, in parallel and resumable.

A :class:`Study` names a grid and a *trial function*. Each cell of the grid
(one scenario, method, size, noise level and trial index) is one task; its
random seed depends on the study's seed, the scenario, the size, the noise
level and the trial index but **not** on the method, so every method of a
study is run on the same data.

Tasks run on local processes with joblib, or on a Dask cluster when a
scheduler address is given (``dask.distributed`` is an optional extra). Each
finished task is appended at once, as one JSON line, to ``trials.jsonl`` in the
study's folder; a study that is interrupted (killed, or stopped by an
exception) and run again skips every task already stored and computes only the
rest. The results are one tidy table (one row per stored row of a trial,
columns for the grid and for the trial's measurements), written as CSV and
Parquet.

A trial function has the signature ``trial(config, rng) -> list[dict]``:
``config`` is a :class:`dict` with the keys of :data:`GRID_KEYS` plus the
study's ``params``; ``rng`` is a :class:`numpy.random.Generator`. It must be a
module-level function (it is pickled to the worker processes).
"""

from __future__ import annotations

import json
import os
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from itertools import product
from pathlib import Path

import numpy as np

from relax.jsonio import dumps, nan_to_none, to_jsonable

__all__ = [
    "Study",
    "GRID_KEYS",
    "TIMING_COLUMNS",
    "RECORDS",
    "write_table",
    "run_study",
    "load_table",
    "trial_seed",
    "task_key",
]

#: Grid columns of every table, in order.
GRID_KEYS = ("scenario", "method", "size", "noise", "trial")
#: Columns that hold wall-clock times: the only ones that differ between two runs of a study.
TIMING_COLUMNS = ("time_s", "init_time_s", "refine_time_s", "time_ms", "task_s")

#: The file of a study's folder that holds its finished tasks, one JSON line each.
RECORDS = "trials.jsonl"


def _stable_int(value) -> int:
    """A process-independent 32-bit integer for a grid value (Python's ``hash`` is salted)."""
    return zlib.crc32(repr(value).encode())


def trial_seed(seed, scenario, size, noise, trial, share_sizes=False) -> np.random.SeedSequence:
    """The seed of one task: independent of the method, so all methods see the same data.

    With ``share_sizes`` the size is left out too, so that a scenario drawing a
    fixed pool of measurements and training on its first ``size`` gives nested
    training sets (as the paper's figure 2 does).
    """
    key = [int(seed), _stable_int(scenario), _stable_int(noise), int(trial)]
    if not share_sizes:
        key.insert(2, int(size))
    return np.random.SeedSequence(key)


def task_key(config) -> str:
    """The identity of a task in the stored records."""
    return dumps([config[k] for k in GRID_KEYS])


@dataclass(frozen=True)
class Study:
    """A declared study.

    Parameters
    ----------
    name : str
        Used for the folder and the progress bar.
    trial : callable
        ``trial(config, rng) -> list[dict]`` (see the module docstring).
    scenarios, methods, sizes, noise_levels : sequence
        The grid; noise levels are numbers or names that the scenario understands.
    trials : int
        Repetitions of each cell (different data).
    seed : int
    params : dict
        Extra, JSON-serialisable settings passed to every trial in its ``config``.
        They are not part of a task's identity in the stored records (only the
        grid is), so a setting that changes results belongs in the grid or in
        another folder.
    share_sizes : bool
        Leave the size out of the seed (see :func:`trial_seed`).
    """

    name: str
    trial: Callable
    scenarios: tuple
    methods: tuple
    sizes: tuple = (0,)
    noise_levels: tuple = (1.0,)
    trials: int = 1
    seed: int = 0
    params: dict = field(default_factory=dict)
    share_sizes: bool = False

    def __post_init__(self):
        for key in ("scenarios", "methods", "sizes", "noise_levels"):
            value = tuple(getattr(self, key))
            if not value:
                raise ValueError(
                    f"Expected `{key}` of study {self.name!r} to be non-empty, got {value!r}"
                )
            object.__setattr__(self, key, value)
        if int(self.trials) < 1:
            raise ValueError(f"Expected `trials` >= 1, got {self.trials!r}")
        if not callable(self.trial):
            raise ValueError(f"Expected `trial` to be callable, got {type(self.trial).__name__}")

    def configs(self) -> list[dict]:
        """Every task of the grid, in a fixed order."""
        out = []
        for sc, noise, size, t, method in product(
            self.scenarios, self.noise_levels, self.sizes, range(int(self.trials)), self.methods
        ):
            cfg = {"scenario": sc, "method": method, "size": size, "noise": noise, "trial": t}
            cfg.update(self.params)
            out.append(cfg)
        return out

    def __len__(self):
        return (
            len(self.scenarios)
            * len(self.methods)
            * len(self.sizes)
            * len(self.noise_levels)
            * int(self.trials)
        )


def _execute(trial, config, seed, share_sizes):
    """Run one task (in a worker): the trial's rows with the grid columns and the task's time."""
    ss = trial_seed(
        seed, config["scenario"], config["size"], config["noise"], config["trial"], share_sizes
    )
    t0 = time.perf_counter()
    rows = trial(dict(config), np.random.default_rng(ss))
    wall = time.perf_counter() - t0
    if isinstance(rows, dict):
        rows = [rows]
    grid = {k: config[k] for k in GRID_KEYS}
    rows = [{**grid, **to_jsonable(r, nan_to_none)} for r in rows]
    return {"key": task_key(config), "task_s": wall, "rows": rows}


def _read_records(path) -> dict:
    """Stored records by key; a last line cut short by a kill is ignored."""
    done = {}
    if not path.exists():
        return done
    with open(path) as fh:
        for line in fh:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            done[rec["key"]] = rec
    return done


class _Store:
    """Appends one record per finished task and flushes it to disk before the next."""

    def __init__(self, path):
        self.path = path
        # A line cut short by a kill would glue onto the next record: start on a fresh line.
        if path.exists() and path.stat().st_size:
            with open(path, "rb") as fh:
                fh.seek(-1, os.SEEK_END)
                if fh.read(1) != b"\n":
                    with open(path, "a") as out:
                        out.write("\n")
        self.fh = open(path, "a")

    def add(self, record):
        self.fh.write(dumps(record) + "\n")
        self.fh.flush()
        os.fsync(self.fh.fileno())

    def close(self):
        self.fh.close()


def _progress(total, desc, enabled):
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is a dependency, but a bar is never worth failing a study for
        return None
    return tqdm(total=total, desc=desc, unit="trial", disable=not enabled, leave=False)


def _local(study, todo, jobs):
    if jobs == 1:
        for cfg in todo:
            yield _execute(study.trial, cfg, study.seed, study.share_sizes)
        return
    from joblib import Parallel, delayed

    par = Parallel(n_jobs=jobs, return_as="generator_unordered", batch_size=1)
    yield from par(
        delayed(_execute)(study.trial, cfg, study.seed, study.share_sizes) for cfg in todo
    )


def _dask(study, todo, scheduler):
    try:
        from dask.distributed import Client, as_completed
    except ImportError:
        raise ValueError(
            "Running a study on a Dask scheduler needs dask.distributed: pip install 'axbycz[dask]'"
        ) from None
    client = scheduler if hasattr(scheduler, "submit") else Client(scheduler)
    try:
        futures = [
            client.submit(_execute, study.trial, cfg, study.seed, study.share_sizes, pure=False)
            for cfg in todo
        ]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        if client is not scheduler:
            client.close()


def run_study(study: Study, out, jobs=1, scheduler=None, progress=True):
    """Run (or resume) a study and return its tidy table.

    Parameters
    ----------
    study : Study
    out : path
        The study's folder; ``trials.jsonl`` (the records), ``table.csv`` and
        ``table.parquet`` are written there.
    jobs : int
        Local worker processes (joblib); ``-1`` for one per core.
    scheduler : str or dask.distributed.Client, optional
        A Dask scheduler address (``tcp://host:8786``) or a client; then the
        tasks run on that cluster and ``jobs`` is ignored.
    progress : bool
        Show a progress bar (tqdm).

    Returns
    -------
    pandas.DataFrame
        One row per row returned by the trials, sorted by the grid columns.

    Notes
    -----
    Exceptions raised by a trial stop the study; the tasks finished before
    stay stored. A task's identity is its grid cell, and its seed depends only
    on the cell, so a quick and a full version of a study in the same folder
    share the cells they have in common. Trial functions that want a method's failure to be a result
    (a failure rate) catch it themselves and return a row saying so.
    """
    if not isinstance(study, Study):
        raise ValueError(f"Expected `study` to be a Study, got {type(study).__name__}")
    if scheduler is None and (not isinstance(jobs, int) or jobs == 0 or jobs < -1):
        raise ValueError(f"Expected `jobs` to be a positive integer or -1, got {jobs!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / RECORDS
    done = _read_records(path)
    configs = study.configs()
    todo = [c for c in configs if task_key(c) not in done]
    store = _Store(path)
    bar = _progress(len(configs), study.name, progress and bool(todo))
    if bar is not None:
        bar.update(len(configs) - len(todo))
    try:
        results = (
            _dask(study, todo, scheduler) if scheduler is not None else _local(study, todo, jobs)
        )
        for rec in results:
            store.add(rec)
            done[rec["key"]] = rec
            if bar is not None:
                bar.update(1)
    finally:
        store.close()
        if bar is not None:
            bar.close()
    wanted = {task_key(c) for c in configs}
    table = _table([done[k] for k in done if k in wanted])
    write_table(table, out / "table")
    return table


def _table(records):
    import pandas as pd

    rows = [r for rec in records for r in rec["rows"]]
    df = pd.DataFrame(rows)
    if df.empty:
        return pd.DataFrame(columns=list(GRID_KEYS))
    df = df.sort_values(list(GRID_KEYS) + (["sample"] if "sample" in df else []), kind="stable")
    return df.reset_index(drop=True)


def write_table(df, stem):
    """Write ``stem.csv`` and ``stem.parquet`` (pyarrow is a dependency of the project)."""
    stem = Path(stem)
    df.to_csv(stem.with_suffix(".csv"), index=False)
    tab = df.copy()
    # Parquet wants one type per column: noise levels may be numbers or names.
    for col in tab.columns:
        if tab[col].dtype == object and tab[col].map(type).nunique() > 1:
            tab[col] = tab[col].astype(str)
    tab.to_parquet(stem.with_suffix(".parquet"), index=False)


def load_table(out):
    """The table of a study folder (from its records, so also of an unfinished study)."""
    return _table(list(_read_records(Path(out) / RECORDS).values()))
