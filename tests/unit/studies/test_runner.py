"""The study runner: grid and seeds, resuming after an interruption, joblib and Dask alike."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from studies.runner import (
    GRID_KEYS,
    RECORDS,
    TIMING_COLUMNS,
    Study,
    load_table,
    run_study,
    task_key,
    trial_seed,
)

HERE = Path(__file__).resolve().parent


# --- trial functions (module level: joblib and the subprocess import them) -----------------------


def counting_trial(config, rng):
    """Draws from the task's rng (so the table checks the seeding); a marker file per call."""
    marks = Path(config["marks"])
    (marks / f"{config['method']}-{config['size']}-{config['trial']}-{time.time_ns()}").touch()
    fail_after = config.get("fail_after")
    if fail_after is not None and len(list(marks.iterdir())) > fail_after:
        raise RuntimeError("injected failure")
    time.sleep(config.get("sleep", 0.0))
    return [{"value": float(rng.standard_normal()), "second": float(rng.random())}]


def _calls(marks):
    out = {}
    for p in Path(marks).iterdir():
        key = p.name.rsplit("-", 1)[0]
        out[key] = out.get(key, 0) + 1
    return out


def _study(marks, **params):
    return Study(
        "t",
        counting_trial,
        scenarios=("s",),
        methods=("a", "b"),
        sizes=(10, 20),
        noise_levels=(1.0,),
        trials=3,
        seed=7,
        params={"marks": str(marks), **params},
    )


def _values(df):
    return df.drop(columns=[c for c in TIMING_COLUMNS if c in df]).reset_index(drop=True)


# --- grid and seeds ---------------------------------------------------------------------------


def test_grid_covers_every_cell_once_and_seeds_ignore_the_method(tmp_path):
    st = _study(tmp_path)
    cfgs = st.configs()
    assert len(cfgs) == len(st) == 2 * 2 * 3
    assert len({task_key(c) for c in cfgs}) == len(cfgs)
    # the same data for every method: the seed depends on everything but the method

    def s(**k):
        return (
            trial_seed(7, "s", k.get("size", 10), 1.0, k.get("trial", 0)).generate_state(4).tolist()
        )

    assert s() == s()
    assert s(size=20) != s() and s(trial=1) != s()
    assert (
        trial_seed(7, "s", 10, 1.0, 0, share_sizes=True).generate_state(4).tolist()
        == trial_seed(7, "s", 20, 1.0, 0, share_sizes=True).generate_state(4).tolist()
    )
    marks = tmp_path / "m"
    marks.mkdir()
    df = run_study(_study(marks), tmp_path / "out", progress=False)
    a = df[df.method == "a"]["value"].to_numpy()
    b = df[df.method == "b"]["value"].to_numpy()
    np.testing.assert_array_equal(a, b)
    assert len(set(a)) == len(a)  # but different cells got different data


def test_bad_arguments_raise_value_errors(tmp_path):
    with pytest.raises(ValueError, match="methods"):
        Study("t", counting_trial, scenarios=("s",), methods=())
    with pytest.raises(ValueError, match="trials"):
        Study("t", counting_trial, scenarios=("s",), methods=("a",), trials=0)
    with pytest.raises(ValueError, match="jobs"):
        run_study(_study(tmp_path), tmp_path / "o", jobs=0, progress=False)
    with pytest.raises(ValueError, match="Study"):
        run_study("nope", tmp_path / "o")


# --- resuming ----------------------------------------------------------------------------------


def test_exception_after_k_trials_then_resume_recomputes_nothing_finished(tmp_path):
    marks = tmp_path / "m"
    marks.mkdir()
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="injected"):
        run_study(_study(marks, fail_after=5), out, progress=False)
    stored = [json.loads(line)["key"] for line in (out / RECORDS).read_text().splitlines()]
    assert len(stored) == 5
    first = _calls(marks)
    df = run_study(_study(marks), out, progress=False)
    calls = _calls(marks)
    assert len(df) == 12
    # before the stop: 5 stored + 1 that raised; after: the 7 cells not stored (the one that
    # raised among them)
    assert sum(calls.values()) == 6 + 7
    done = {tuple(json.loads(k)[i] for i in (1, 2, 4)) for k in stored}
    for method, size, trial in done:
        assert calls[f"{method}-{size}-{trial}"] == 1, "a stored trial was computed again"
    assert sum(first.values()) == 6
    # and the result is the table of an uninterrupted run
    marks2 = tmp_path / "m2"
    marks2.mkdir()
    ref = run_study(_study(marks2), tmp_path / "ref", progress=False)
    pd.testing.assert_frame_equal(_values(df), _values(ref))


def test_killed_subprocess_then_resume(tmp_path):
    marks = tmp_path / "m"
    marks.mkdir()
    out = tmp_path / "out"
    code = (
        f"import sys; sys.path.insert(0, {str(HERE)!r}); import test_runner as t; "
        f"from studies.runner import run_study; "
        f"run_study(t._study({str(marks)!r}, sleep=0.2), {str(out)!r}, progress=False)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code])
    rec = out / RECORDS
    deadline = time.time() + 60
    try:
        while time.time() < deadline:
            if rec.exists() and len(rec.read_text().splitlines()) >= 4:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the subprocess stored no trials in 60 s")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    stored = {json.loads(line)["key"] for line in rec.read_text().splitlines() if line.strip()}
    assert 4 <= len(stored) < 12
    df = run_study(_study(marks), out, progress=False)
    calls = _calls(marks)
    assert len(df) == 12 and set(df.groupby(list(GRID_KEYS)).size()) == {1}
    for k in stored:
        _, method, size, _, trial = json.loads(k)
        assert calls[f"{method}-{size}-{trial}"] == 1
    assert load_table(out).shape == df.shape


def test_tables_written_as_csv_and_parquet(tmp_path):
    marks = tmp_path / "m"
    marks.mkdir()
    df = run_study(_study(marks), tmp_path / "out", progress=False)
    csv = pd.read_csv(tmp_path / "out" / "table.csv")
    pq = pd.read_parquet(tmp_path / "out" / "table.parquet")
    assert list(csv.columns)[:5] == list(GRID_KEYS)
    np.testing.assert_allclose(csv["value"], df["value"])
    np.testing.assert_allclose(pq["value"], df["value"])


# --- parallel backends give the same table ------------------------------------------------------


def _small_fig2():
    from studies.catalog.paper_fig2 import trial

    return Study(
        "fig2-small",
        trial,
        scenarios=("paper31",),
        methods=("dq", "dq+ml"),
        sizes=(10, 20),
        noise_levels=(1.0,),
        trials=2,
        seed=3,
    )


def test_joblib_processes_give_the_serial_table(tmp_path):
    serial = run_study(_small_fig2(), tmp_path / "serial", jobs=1, progress=False)
    par = run_study(_small_fig2(), tmp_path / "par", jobs=2, progress=False)
    assert serial["ok"].all()
    pd.testing.assert_frame_equal(_values(serial), _values(par))


def test_dask_local_cluster_gives_the_local_table(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    local = run_study(_small_fig2(), tmp_path / "local", jobs=1, progress=False)
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        with distributed.Client(cluster) as client:
            by_address = run_study(
                _small_fig2(),
                tmp_path / "dask",
                scheduler=cluster.scheduler_address,
                progress=False,
            )
            assert client.scheduler_info()["workers"]
    pd.testing.assert_frame_equal(_values(local), _values(by_address))


def test_a_record_cut_short_by_a_kill_is_ignored_and_recomputed(tmp_path):
    marks = tmp_path / "m"
    marks.mkdir()
    out = tmp_path / "out"
    ref = run_study(_study(marks), out, progress=False)
    lines = (out / RECORDS).read_text().splitlines()
    # the last record half written, as a kill during the write leaves it
    (out / RECORDS).write_text("\n".join(lines[:-1]) + "\n" + lines[-1][: len(lines[-1]) // 2])
    again = run_study(_study(marks), out, progress=False)
    pd.testing.assert_frame_equal(_values(again), _values(ref))
    assert sum(_calls(marks).values()) == 12 + 1  # only the cut record was computed again
    assert len([json.loads(line) for line in (out / RECORDS).read_text().splitlines()[-1:]]) == 1
