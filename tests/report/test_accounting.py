"""Compute accounting: what is in flight, per Table 3 cell."""

import json

import pandas as pd

from imitate.report.accounting import in_flight_cells, iterations_done, time_left


def test_in_flight_cells_name_the_furthest_run_of_each_cell(tmp_path):
    def run(algo, k, seed, rows, lam=0.0, finished=False):
        d = tmp_path / "runs" / "humanoid" / algo / f"trajs-{k}" / f"seed-{seed}"
        d.mkdir(parents=True)
        cfg = {"task": "humanoid", "algo": algo, "trajectories": k, "seed": seed,
               "causal_entropy": lam, "trpo": {"iterations": 1501},
               "budget_eval": {"every": 25, "episodes": 10}}  # fmt: skip
        (d / "config.json").write_text(json.dumps(cfg))
        lines = ["iter,budget_eval_mean"] + [f"{i},{v}" for i, v in enumerate(rows)]
        (d / "progress.csv").write_text("\n".join(lines) + "\n")
        (d / "checkpoint.pt").write_bytes(b"ckpt")
        if finished:
            (d / "eval.json").write_text("{}")

    run("gail", 80, 0, ["nan", 100.0, "nan", 8868.444])
    run("gail", 80, 1, ["nan", 5.0])
    run("gail", 160, 0, ["nan"])
    run("gail", 240, 0, ["nan", 1.0], lam=0.01)  # a λ study's run: not a verdict cell
    run("bc", 80, 0, ["nan"] * 9, finished=True)  # finished: not in flight
    assert in_flight_cells(tmp_path) == {
        ("humanoid", "gail", 80): "2 in flight, the furthest 4 of 1501 iterations, last "
        "budget-curve score 8868.44 (10 episodes)",
        ("humanoid", "gail", 160): "in flight: 1 of 1501 iterations",
    }


def test_iterations_done_counts_progress_rows_against_the_recorded_budget():
    prog = pd.DataFrame({"iteration": [0, 1, 2]})
    assert iterations_done({"trpo": {"iterations": 501}}, prog) == "3 of 501 iterations"
    # a config without its budget (an unreadable or older file) still says how far it came
    assert iterations_done({}, pd.DataFrame()) == "0 of ? iterations"


def test_time_left_is_the_iterations_left_at_the_median_pace_of_the_latest_25(tmp_path):
    rows = [f"{i},{1.0 if i < 5 else 3.0},1.0,0" for i in range(30)]  # the first 5 faster
    (tmp_path / "timing.csv").write_text("iter,sample_s,update_s,steps_per_s\n" + "\n".join(rows))
    cfg, prog = {"trpo": {"iterations": 130}}, pd.DataFrame({"iter": range(30)})
    # the latest 25 rows take 4 s each: 100 iterations left -> 400 s
    assert time_left(tmp_path, cfg, prog) == "7 min"
    assert time_left(tmp_path, {"trpo": {"iterations": 2030}}, prog) == "2.2 h"  # 8000 s
    assert time_left(tmp_path, {"trpo": {"iterations": 30}}, prog) == "0 min"
    # no budget, no timing file, or a torn one: nothing to project
    assert time_left(tmp_path, {}, prog) == ""
    (tmp_path / "timing.csv").write_text("iter,sam")
    assert time_left(tmp_path, cfg, prog) == ""
    assert time_left(tmp_path / "none", cfg, prog) == ""
