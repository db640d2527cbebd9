"""Budget curves, and nothing lost across a stop (``run-all --until``)."""

import csv
import json
import shutil
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.cli.options import describe_until, parse_until
from imitate.registry.tasks import ALGO_VERSIONS, TASKS
from imitate.stages import imitation
from imitate.stages.harness import BUDGET_KEYS, RunStopped
from imitate.store.runs import ImitateError, file_sha256
from imitate.sweep import run_all as sweep

CARTPOLE = TASKS["cartpole"]
TIMING = ("sample_s", "update_s")


def _rows(out):
    return list(csv.DictReader((out / "progress.csv").open()))


def _training(rows):
    return [{k: v for k, v in r.items() if k not in BUDGET_KEYS} for r in rows]


def _out(results, algo="gail", k=1):
    return imitation.run_dir(results, "cartpole", algo, k, 0, 0.0)


def test_budget_curve_changes_no_training_number(cartpole_results, tmp_path, monkeypatch):
    # GIVEN the same GAIL run with budget evaluations after every 2nd iteration and without any
    other = tmp_path / "other"
    shutil.copytree(cartpole_results, other)
    monkeypatch.setattr(imitation, "BUDGET_EVAL_EVERY", 2)
    a = imitation.run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=5, batch_size=500)
    monkeypatch.setattr(imitation, "BUDGET_EVAL_EVERY", 0)
    b = imitation.run(CARTPOLE, "gail", 1, 0, other, iterations=5, batch_size=500)
    # THEN training and evaluation are bit-identical, and the curve has rows at 2, 4 and the end
    assert a == b
    rows, plain = _rows(_out(cartpole_results)), _rows(_out(other))
    assert _training(rows) == plain
    scored = [r["iter"] for r in rows if r["budget_eval_mean"] != "nan"]
    assert scored == ["1", "3", "4"]  # after 2, 4 and 5 iterations (iter is 0-based)
    assert all(0 < float(r["budget_eval_mean"]) <= 200 for r in rows if r["iter"] in scored)


def test_a_stopped_run_resumes_in_a_fresh_clone_bit_identically(cartpole_results, tmp_path):
    ref = tmp_path / "ref"
    shutil.copytree(cartpole_results, ref)
    want = imitation.run(CARTPOLE, "gail", 1, 0, ref, iterations=6, batch_size=500)
    assert not (_out(ref) / "checkpoint.pt").exists()  # a finished run keeps no checkpoint
    # WHEN a run is stopped after 3 iterations (as --until does) ...
    calls = []
    with pytest.raises(RunStopped, match="stopped after iteration 3 of 6"):
        imitation.run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=6, batch_size=500,
                      stop=lambda: calls.append(1) or len(calls) >= 3)  # fmt: skip
    out = _out(cartpole_results)
    assert (out / "checkpoint.pt").exists() and not (out / "eval.json").exists()
    listed = CliRunner().invoke(app, ["in-flight", "--results", str(cartpole_results)])
    assert listed.output.split() == [str(out / "checkpoint.pt")]
    # ... and only what git carries (the committed files) reaches a fresh clone
    clone = tmp_path / "clone"
    (clone / "data/cartpole").mkdir(parents=True)
    shutil.copy(cartpole_results / "data/cartpole/demos.npz", clone / "data/cartpole")
    moved = _out(clone)
    moved.mkdir(parents=True)
    for name in ("checkpoint.pt", "config.json", "progress.csv", "timing.csv"):
        shutil.copy(out / name, moved / name)
    got = imitation.run(CARTPOLE, "gail", 1, 0, clone, iterations=6, batch_size=500)
    # THEN the resumed run equals the uninterrupted one, and drops its checkpoint
    assert got == want
    assert (moved / "eval.json").read_bytes() == (_out(ref) / "eval.json").read_bytes()
    strip = [{k: v for k, v in r.items() if k not in TIMING} for r in _rows(moved)]
    assert strip == [{k: v for k, v in r.items() if k not in TIMING} for r in _rows(_out(ref))]
    assert not (moved / "checkpoint.pt").exists()
    trained_by = json.loads((moved / "config.json").read_text())["trained_by"]
    assert [t["from_iteration"] for t in trained_by] in ([0], [0, 3])  # one revision, or two


def test_a_checkpoint_of_an_older_algorithm_or_dataset_is_not_resumed(cartpole_results):
    # GIVEN a GAIL run stopped in flight, WHEN its recorded algorithm version or dataset is not
    # this code's (a fidelity fix or a resample landed meanwhile), THEN `run` refuses to
    # continue it in one line, and --force starts it over; the same experiment resumes.
    with pytest.raises(RunStopped):
        imitation.run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=4, batch_size=500,
                      stop=lambda: True)  # fmt: skip
    path = _out(cartpole_results) / "config.json"
    good = json.loads(path.read_text())
    for key, bad in (("algo_version", 1), ("dataset", {**good["dataset"], "sha256": "0" * 64})):
        path.write_text(json.dumps({**good, key: bad}))
        with pytest.raises(ImitateError, match="another experiment.*--force"):
            imitation.run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=4, batch_size=500)
    path.write_text(json.dumps({**good, "dataset": {**good["dataset"], "path": "elsewhere"}}))
    resumed = imitation.run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=4,
                            batch_size=500)  # fmt: skip
    with pytest.raises(RunStopped):  # the same start again, then a stale config: --force
        imitation.run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=4, batch_size=500,
                      force=True, stop=lambda: True)  # fmt: skip
    path.write_text(json.dumps({**json.loads(path.read_text()), "algo_version": 1}))
    again = imitation.run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=4, batch_size=500,
                          force=True)  # fmt: skip
    assert again == resumed  # started over from iteration 0: the same seed gives the same run


def test_a_sweep_says_when_a_run_in_flight_must_start_again(cartpole_results, capsys):
    # GIVEN a run stopped in flight whose dataset was resampled since, WHEN a sweep reaches it,
    # THEN it starts again from iteration 0 (its checkpoint is of another experiment) and says
    # so in one line; a run in flight on the same dataset resumes without a word.
    from imitate.sweep.executors import execute

    job = sweep.Job("run", "cartpole", "gail", 4, 0, 0.0, 3, 500)
    for resampled in (False, True):
        shutil.rmtree(_out(cartpole_results, k=4), ignore_errors=True)
        with pytest.raises(RunStopped):
            imitation.run(CARTPOLE, "gail", 4, 0, cartpole_results, iterations=3,
                          batch_size=500, stop=lambda: True)  # fmt: skip
        path = _out(cartpole_results, k=4) / "config.json"
        if resampled:
            good = json.loads(path.read_text())
            path.write_text(
                json.dumps({**good, "dataset": {**good["dataset"], "sha256": "0" * 64}})
            )
        capsys.readouterr()
        assert execute(job, cartpole_results)["status"] == "done"
        err = capsys.readouterr().err
        warning = ("warning: gail cartpole k=4 seed=0 was in flight as another experiment "
                   "(dataset resampled): it starts again from iteration 0")  # fmt: skip
        assert (warning in err) == resampled, err
        assert len(_rows(_out(cartpole_results, k=4))) == 3


def _finished(results, k, train_s):
    out = _out(results, k=k)
    out.mkdir(parents=True)
    digest = file_sha256(results / "data/cartpole/demos.npz")
    (out / "config.json").write_text(json.dumps({
        "task": "cartpole", "algo": "gail", "trajectories": k, "seed": 0, "causal_entropy": 0.0,
        "algo_version": ALGO_VERSIONS["gail"], "dataset": {"sha256": digest},
        "trpo": {"iterations": 301, "batch_size": 5000}}))  # fmt: skip
    (out / "eval.json").write_text(json.dumps({"returns": [200.0], "mean": 200.0, "std": 0.0}))
    (out / "wall.json").write_text(json.dumps({"train_s": train_s}))


def _run_all_until(results, until, *extra):
    """``run-all`` of CartPole GAIL, paper budget, one seed, one job, stopping at ``until``."""
    args = ["run-all", "--tasks", "cartpole", "--algos", "gail", "--preset", "paper", "--seeds",
            "1", "--jobs", "1", "--until", until, *extra, "--results", str(results)]  # fmt: skip
    return CliRunner().invoke(app, args)


def test_until_starts_no_run_that_would_end_later(cartpole_results):
    # GIVEN a finished paper-budget GAIL run that took 10 hours, WHEN run-all --until is 30
    # minutes away, THEN the other sizes of that block are not started, and it says so.
    _finished(cartpole_results, 1, 36000.0)
    job = next(j for j in sweep.grid(["cartpole"], ["gail"], "paper") if j.trajectories == 4)
    assert sweep.estimate_seconds(job, cartpole_results) == 36000.0
    (cartpole_results / "experts/cartpole/eval.json").write_text("{}")  # a finished expert
    until = (datetime.now() + timedelta(minutes=30)).strftime("%Y-%m-%dT%H:%M:%S")
    result = _run_all_until(cartpole_results, until)
    assert result.exit_code == 0, result.output
    assert result.output.count("not started: would not finish before --until") == 3
    assert "0 runs stopped with their checkpoints, 3 not started" in result.output
    assert not list(cartpole_results.glob("runs/cartpole/gail/trajs-4/*/progress.csv"))


@pytest.mark.slow
def test_fill_starts_runs_that_cannot_finish_and_stops_them_at_until(cartpole_results):
    # GIVEN the same 10-hour estimate, WHEN run-all --until is 12 s away with --fill, THEN the
    # next run starts anyway and stops at --until with its checkpoint; the rest do not start.
    _finished(cartpole_results, 1, 36000.0)
    (cartpole_results / "experts/cartpole/eval.json").write_text("{}")
    until = (datetime.now() + timedelta(seconds=12)).strftime("%Y-%m-%dT%H:%M:%S")
    result = _run_all_until(cartpole_results, until, "--fill")
    assert result.exit_code == 0, result.output
    assert "1 runs stopped with their checkpoints, 2 not started" in result.output
    out = _out(cartpole_results, k=4)
    assert (out / "checkpoint.pt").exists() and not (out / "eval.json").exists()
    assert 0 < len(_rows(out)) < 301
    listed = CliRunner().invoke(app, ["in-flight", "--results", str(cartpole_results)])
    assert listed.output.split() == [str(out / "checkpoint.pt")]


def test_fill_needs_until(cartpole_results):
    result = CliRunner().invoke(app, ["run-all", "--fill", "--results", str(cartpole_results)])
    assert result.exit_code == 1
    assert (
        result.output.strip()
        == "error: --fill needs --until (the time at which the started runs stop)"
    )


def test_estimate_falls_back_to_the_experts_rate(cartpole_results):
    (cartpole_results / "experts/cartpole/timing.csv").write_text(
        "iter,sample_s,update_s,steps_per_s\n0,1,1,10000\n1,1,1,20000\n2,1,1,30000\n"
    )
    job = next(j for j in sweep.grid(["cartpole"], ["gail"], "paper") if j.trajectories == 4)
    assert sweep.estimate_seconds(job, cartpole_results) == pytest.approx(1.15 * 301 * 5000 / 2e4)
    bc = next(j for j in sweep.grid(["cartpole"], ["bc"], "paper"))
    assert sweep.estimate_seconds(bc, cartpole_results) is None
    assert np.isfinite(sweep.estimate_seconds(job, cartpole_results))
    # another expert source's tree, with nothing measured, takes the pace of ours
    theirs = cartpole_results / "authors"
    assert sweep.estimate_seconds(job, theirs) is None
    assert sweep.estimate_seconds(job, theirs, pace_from=cartpole_results) == pytest.approx(
        1.15 * 301 * 5000 / 2e4)  # fmt: skip


@pytest.mark.parametrize("bad", ["25:99", "tomorrow", "12-30"])
def test_bad_until_is_one_line(cartpole_results, bad):
    result = CliRunner().invoke(app, ["run-all", "--until", bad, "--results",
                                      str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.output.strip().splitlines() == [
        f"error: --until must be HH:MM or an ISO date and time, got {bad!r}"]  # fmt: skip


def test_until_in_the_past_is_refused_in_one_line(cartpole_results):
    # An ISO time already past would start nothing and stop everything at once: refused.
    past = (datetime.now() - timedelta(minutes=5)).strftime("%Y-%m-%dT%H:%M")
    result = CliRunner().invoke(app, ["run-all", "--until", past, "--results",
                                      str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert result.output.strip().splitlines() == [
        f"error: --until {past} is in the past; give a later date and time"]  # fmt: skip


def test_until_is_announced_with_its_day():
    # An HH:MM already past means tomorrow (a sweep was once started that way by mistake), so
    # run-all's first line names the day and the time left.
    now = datetime(2026, 12, 15, 13, 30).timestamp()
    later = datetime(2026, 12, 15, 16, 0).timestamp()
    assert describe_until(later, now) == "--until 2026-12-15 16:00 (today, 2h30m from now)"
    tomorrow = datetime(2026, 12, 16, 13, 5).timestamp()
    assert describe_until(tomorrow, now) == "--until 2026-12-16 13:05 (tomorrow, 23h35m from now)"
    assert describe_until(datetime(2026, 12, 18, 13, 30).timestamp(), now).startswith(
        "--until 2026-12-18 13:30 (in 3 days, 72h00m"
    )
    # and parse_until's HH:MM lands within the next 24 hours, never in the past
    stop = parse_until((datetime.now() - timedelta(minutes=1)).strftime("%H:%M"))
    assert 0 < stop - datetime.now().timestamp() <= 24 * 3600
    assert "(tomorrow," in describe_until(stop) or "(today," in describe_until(stop)


def test_no_finished_run_keeps_its_checkpoint_in_git():
    # a run's checkpoint leaves git once its eval.json exists (in-flight ones stay)
    import subprocess
    from pathlib import Path

    repo = Path(__file__).resolve().parent.parent
    try:
        tracked = subprocess.run(
            ["git", "ls-files", "results/runs", "results/*/runs"],  # every expert source
            cwd=repo, capture_output=True, text=True,
        ).stdout.split()  # fmt: skip
    except OSError:
        pytest.skip("no git")
    if not tracked:
        pytest.skip("not a git checkout")
    checkpoints = {Path(p).parent for p in tracked if p.endswith("/checkpoint.pt")}
    finished = {Path(p).parent for p in tracked if p.endswith("/eval.json")}
    assert not sorted(checkpoints & finished), "finished runs with a committed checkpoint"


def test_in_flight_lists_every_expert_sources_unfinished_runs(tmp_path):
    # GIVEN runs in flight on our experts, the authors' and ours at their recipe, and a
    # finished one, WHEN listed, THEN every unfinished checkpoint appears once, tree by tree
    def ckpt(tree):
        out = tmp_path / tree / "runs/hopper/gail/trajs-4/seed-0"
        out.mkdir(parents=True)
        (out / "checkpoint.pt").write_bytes(b"")
        return str(out / "checkpoint.pt")

    want = [ckpt(""), ckpt("authors"), ckpt("paper-recipe")]
    finished = tmp_path / "paper-recipe/runs/hopper/gail/trajs-25/seed-0"
    finished.mkdir(parents=True)
    (finished / "checkpoint.pt").write_bytes(b"")
    (finished / "eval.json").write_text("{}")
    listed = CliRunner().invoke(app, ["in-flight", "--results", str(tmp_path)])
    assert listed.exit_code == 0 and listed.output.split() == want
    # --progress: the report's in-flight table, one per source with runs in flight
    (Path(want[1]).parent / "config.json").write_text(json.dumps(
        {"task": "hopper", "algo": "gail", "trajectories": 4, "seed": 0,
         "trpo": {"iterations": 501}}))  # fmt: skip
    (Path(want[1]).parent / "progress.csv").write_text("iter,budget_eval_mean\n0,nan\n1,12.5\n")
    # 499 iterations left at 1.5 s an iteration: 12 min
    (Path(want[1]).parent / "timing.csv").write_text(
        "iter,sample_s,update_s,steps_per_s\n0,1.0,0.5,0\n1,1.0,0.5,0\n"
    )
    shown = CliRunner().invoke(app, ["in-flight", "--results", str(tmp_path), "--progress"])
    assert shown.exit_code == 0 and "checkpoint.pt" not in shown.output
    blocks = shown.output.strip().split("\n\n")
    assert [b.splitlines()[0] for b in blocks] == [f"{tmp_path}:", f"{tmp_path / 'authors'}:",
                                                   f"{tmp_path / 'paper-recipe'}:"]  # fmt: skip
    assert "| hopper | GAIL k=4 seed 0 | 2 of 501 | 12.50 | 12 min |  |" in blocks[1]
    # a mistyped --results is an error, not an empty list that commits nothing
    missing = CliRunner().invoke(app, ["in-flight", "--results", str(tmp_path / "nope")])
    assert missing.exit_code == 1 and missing.output.startswith("error: results directory ")
    assert len(missing.output.strip().splitlines()) == 1
    # and a file given for it says so
    a_file = CliRunner().invoke(app, ["in-flight", "--results", want[0]])
    assert a_file.exit_code == 1
    assert a_file.output == f"error: results directory {want[0]} is not a directory\n"
