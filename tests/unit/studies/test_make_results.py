"""The results page's worker-time line: from the stored trials, else from runs.json."""

import json

from studies.make_results import write_page


def _page(tmp_path, trials=None):
    results = tmp_path / "results"
    out = results / "design"
    out.mkdir(parents=True)
    (out / "summary.csv").write_text("a,b\n1,2\n")
    if trials is not None:  # stored trials: seconds each took in its worker
        (out / "trials.jsonl").write_text("\n".join(json.dumps({"task_s": s}) for s in trials))
    runs = {
        "design": {
            "quick": False,
            "jobs": 1,
            "wall_s": 3.0,
            "summary": {},
            "out_arg": "results",
            "worker_s": 12.0,
        }
    }
    return write_page(results, tmp_path / "RESULTS.md", runs).read_text()


def test_worker_time_from_runs_json_without_stored_trials(tmp_path):
    # trials.jsonl is not committed: a fresh checkout's page keeps the recorded worker time
    assert "(12 s of worker time" in _page(tmp_path)


def test_worker_time_from_stored_trials_first(tmp_path):
    page = _page(tmp_path, trials=[2.0, 4.0])
    assert "(6 s of worker time" in page
    assert "(12 s of worker time" not in page
