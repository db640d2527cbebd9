"""Stage 3: BC, FEM, GTAL and GAIL learn CartPole; files, resuming and bad input."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.tasks import TASKS
from imitate.sim.rollout import Sampler, evaluate
from imitate.stages.expert import RunStopped, load_policy
from imitate.stages.imitation import run, run_dir
from imitate.store.runs import ImitateError

CARTPOLE = TASKS["cartpole"]


def _random_cartpole_returns():
    sampler = Sampler(CARTPOLE)
    return evaluate(sampler, sampler.random_actor(), 50, seed=0).returns


def test_bc_from_ten_trajectories_beats_random(cartpole_results):
    # GIVEN 200 expert pairs, WHEN cloned for the paper's 1001 steps, THEN the clone's 50
    # returns all beat the random policy's mean, and a permutation test separates them.
    record = run(CARTPOLE, "bc", 10, 0, cartpole_results)
    bc, rand = np.array(record["returns"]), _random_cartpole_returns()
    assert bc.mean() > 100 > 2 * rand.mean()
    pooled, rng = np.concatenate([bc, rand]), np.random.default_rng(0)
    diffs = [rng.permutation(pooled)[:50].mean() - rng.permutation(pooled)[50:].mean()
             for _ in range(200)]  # fmt: skip
    assert bc.mean() - rand.mean() > max(diffs)


# After 25 of the paper's 300 iterations GTAL has solved CartPole (200 is the cap); FEM, whose
# bound starts at 0 as Ho's, dips to about 180 between iterations 14 and 28 and then
# holds 200, so it gets 35; GAIL is still oscillating at 25 (its batch returns swing between
# about 110 and 200 across seeds), so its bar is far above random (about 22) rather than the cap.
@pytest.mark.parametrize(("algo", "bar", "iters"), [("gail", 150, 25), ("fem", 195, 35),
                                                    ("gtal", 195, 25)])  # fmt: skip
def test_trpo_imitation_learns_cartpole_from_one_trajectory(cartpole_results, algo, bar, iters):
    record = run(CARTPOLE, algo, 1, 0, cartpole_results, iterations=iters)
    assert record["mean"] >= bar, record["mean"]
    out = run_dir(cartpole_results, "cartpole", algo, 1, 0, 0.0)
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert len(rows) == iters and float(rows[-1]["return_mean"]) > 4 * float(rows[0]["return_mean"])
    figures = {"gail": "disc_acc_expert", "fem": "fem_l2", "gtal": "gtal_vmin"}[algo]
    assert figures in rows[0]


def test_run_writes_config_progress_policy_eval(cartpole_results):
    run(CARTPOLE, "gail", 4, 3, cartpole_results, iterations=2, batch_size=500)
    out = run_dir(cartpole_results, "cartpole", "gail", 4, 3, 0.0)
    config = json.loads((out / "config.json").read_text())
    assert {k: config[k] for k in ("task", "algo", "trajectories", "seed", "causal_entropy")} == {
        "task": "cartpole", "algo": "gail", "trajectories": 4, "seed": 3, "causal_entropy": 0.0,
    }  # fmt: skip
    assert config["dataset"]["pairs"] == 80 and config["trpo"]["hidden"] == [100, 100]
    assert {"git_revision", "versions"} <= set(config)
    header = (out / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"return_mean", "disc_loss", "disc_acc_expert", "disc_acc_policy"} <= set(header)
    evaluation = json.loads((out / "eval.json").read_text())
    assert len(evaluation["returns"]) == 50
    policy, _ = load_policy(out / "policy.pt", CARTPOLE)
    assert policy.hidden == (100, 100)


def test_resumed_gail_equals_uninterrupted(cartpole_results):
    a, b = cartpole_results / "a", cartpole_results / "b"
    for d in (a, b):
        (d / "data").mkdir(parents=True)
        (d / "data/cartpole").symlink_to(cartpole_results / "data/cartpole")
    run(CARTPOLE, "gail", 1, 0, a, iterations=4, batch_size=600)
    asked = iter(range(10))
    with pytest.raises(RunStopped):  # stopped after its 2nd iteration, checkpoint kept
        run(CARTPOLE, "gail", 1, 0, b, iterations=4, batch_size=600, stop=lambda: next(asked) == 1)
    run(CARTPOLE, "gail", 1, 0, b, iterations=4, batch_size=600)  # resumes, with D's state
    pa, pb = (run_dir(d, "cartpole", "gail", 1, 0, 0.0) / "progress.csv" for d in (a, b))
    assert pa.read_text() == pb.read_text()


def test_causal_entropy_changes_the_reward_and_the_path(cartpole_results):
    run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=1, batch_size=300,
        causal_entropy=0.01)  # fmt: skip
    out = run_dir(cartpole_results, "cartpole", "gail", 1, 0, 0.01)
    assert out.parent.parent.name == "gail-ent0.01"
    row = next(csv.DictReader((out / "progress.csv").open()))
    # Iteration 0: D outputs 0, so the GAIL reward is log 2; the bonus -0.01 log pi adds
    # 0.01 x the entropy of a near-uniform 2-action softmax, about 0.01 log 2.
    assert float(row["reward_mean"]) == pytest.approx(np.log(2) * 1.01, rel=1e-3)


runner = CliRunner()


@pytest.mark.parametrize(
    "args, match",
    [
        (["run", "dagger", "cartpole", "--trajectories", "1"], "unknown algorithm 'dagger'"),
        (["run", "gail", "cartpole", "--trajectories", "11"], "holds 10 trajectories; 11"),
        (["run", "gail", "cartpole", "--trajectories", "0"], "must be positive"),
        (["run", "bc", "cartpole", "--trajectories", "1", "--causal-entropy", "0.1"], "not bc"),
        (["run", "gail", "cartpole", "--trajectories", "1", "--causal-entropy", "-1"], ">= 0"),
        (["run", "gail", "cartpole", "--trajectories", "1", "--causal-entropy", "nan"], ">= 0"),
        (["run", "gail", "pong", "--trajectories", "1"], "unknown task"),
    ],
)
def test_bad_input_is_one_line(cartpole_results, args, match):
    result = runner.invoke(app, [*args, "--results", str(cartpole_results)])
    assert result.exit_code == 1 and "Traceback" not in result.output, result.output
    lines = [x for x in result.output.splitlines() if x.strip()]
    assert len(lines) == 1 and match in lines[0], result.output


def test_missing_dataset(tmp_path):
    with pytest.raises(ImitateError, match="missing dataset"):
        run(CARTPOLE, "gail", 1, 0, tmp_path)


def test_run_never_replaces_a_finished_run_of_another_config(cartpole_results, monkeypatch):
    # GIVEN a finished BC run at the paper's 1001 steps, WHEN `imitate run` asks for 10 steps in
    # the same place, THEN it refuses in one line naming the difference and the ways out, and
    # the result is untouched; --force replaces it.
    args = ["run", "bc", "cartpole", "--trajectories", "1", "--results", str(cartpole_results)]
    assert runner.invoke(app, args).exit_code == 0
    out = run_dir(cartpole_results, "cartpole", "bc", 1, 0, 0.0)
    before, config = (out / "eval.json").read_bytes(), (out / "config.json").read_bytes()
    result = runner.invoke(app, [*args, "--iterations", "10"])
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "holds a finished run of another configuration (bc.steps: 1001 -> 10)" in result.output
    assert "--force" in result.output and "--results" in result.output
    assert (out / "eval.json").read_bytes() == before
    # the same run, with --results spelled another way, is the same run: reused, not retrained
    monkeypatch.chdir(cartpole_results.parent)
    again = ["run", "bc", "cartpole", "--trajectories", "1", "--results",
             f"./{cartpole_results.name}/../{cartpole_results.name}"]  # fmt: skip
    assert runner.invoke(app, again).exit_code == 0
    assert (out / "config.json").read_bytes() == config  # not retrained: its dataset path stays
    forced = runner.invoke(app, [*args, "--iterations", "10", "--force"])
    assert forced.exit_code == 0 and json.loads((out / "eval.json").read_text())["mean"] < 200


def test_a_finished_trpo_run_is_refused_too(cartpole_results):
    run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=2, batch_size=500)
    with pytest.raises(ImitateError, match=r"trpo.iterations: 2 -> 3"):
        run(CARTPOLE, "gail", 1, 0, cartpole_results, iterations=3, batch_size=500)


@pytest.mark.mujoco
def test_humanoid_gail_runs_stops_and_resumes_at_a_tiny_budget(tmp_path):
    # GIVEN Humanoid's whole pipeline at a tiny budget (a barely trained expert falls within
    # tens of steps, so its 243 stored trajectories are short), WHEN GAIL k=80 is stopped after
    # one iteration and resumed, THEN its files are those of any run: the 348-d observations,
    # a checkpoint of about a megabyte, one progress row an iteration, an evaluation
    from imitate.stages.demos import load_demos, sample_data
    from imitate.stages.expert import train_expert

    task = TASKS["humanoid"]
    train_expert(task, tmp_path, seed=0, iterations=1, batch_size=1000)
    meta = sample_data(task, tmp_path, seed=0)
    assert meta["stored"] == 243 and task.obs_dim == 348
    demos = load_demos(tmp_path, task, 80)
    assert demos.obs.shape[1] == 348 and np.isfinite(demos.obs).all()
    with pytest.raises(RunStopped, match="stopped after iteration 1 of 2"):
        run(task, "gail", 80, 0, tmp_path, iterations=2, batch_size=1000, stop=lambda: True)
    out = run_dir(tmp_path, "humanoid", "gail", 80, 0, 0.0)
    assert 0.2e6 < (out / "checkpoint.pt").stat().st_size < 5e6
    record = run(task, "gail", 80, 0, tmp_path, iterations=2, batch_size=1000)
    rows = list(csv.DictReader((out / "progress.csv").open()))
    assert [r["iter"] for r in rows] == ["0", "1"]
    assert not (out / "checkpoint.pt").exists() and len(record["returns"]) == 50
    assert json.loads((out / "config.json").read_text())["trpo"]["iterations"] == 2
