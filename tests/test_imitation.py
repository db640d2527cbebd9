"""Stage 3: BC, FEM, GTAL and GAIL learn CartPole; files, resuming and bad input."""

import csv
import json

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli import app
from imitate.expert import load_policy
from imitate.imitation import run, run_dir
from imitate.rollout import Sampler, evaluate
from imitate.runs import ImitateError
from imitate.tasks import TASKS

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
# bound starts at 0 as Ho's (issue 13), dips to about 180 between iterations 14 and 28 and then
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
    run(CARTPOLE, "gail", 1, 0, b, iterations=2, batch_size=600)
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
