"""``imitate draws``: other draws of a dataset's expert, each what ``sample-data`` would write."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.tasks import get_task
from imitate.report.dataset_draws import draws_table
from imitate.stages.demos import load_dataset, sample_data
from imitate.stages.draws import sample_draws


def _invoke(*args):
    return CliRunner().invoke(app, [str(a) for a in args])


@pytest.fixture
def sampled(cartpole_results):
    """The committed CartPole expert's dataset of 3 trajectories (the pool stores 3 + 7 - 1)."""
    sample_data(get_task("cartpole"), cartpole_results, trajectories=3, force=True)
    return cartpole_results


def test_each_draw_is_what_sample_data_writes_at_its_seed_and_draws_resume(sampled, tmp_path):
    task = get_task("cartpole")
    result = _invoke("draws", "cartpole", "--draws", 2, "--results", sampled)
    assert result.exit_code == 0, result.output
    assert "2 draws beside the dataset (seed 0)" in result.output and "first    1:" in result.output
    rec = json.loads((sampled / "data/cartpole/draws.json").read_text())
    assert rec["seeds"] == [1, 2] and rec["git_revision"] and rec["versions"]
    dataset = load_dataset(sampled / "data/cartpole/demos.npz", task)
    assert rec["dataset"]["returns"] == dataset.returns.tolist()
    # draw 2 (seed 2) is, trajectory by trajectory, the dataset ``sample-data --seed 2`` writes
    other = tmp_path / "other"
    (other / "experts/cartpole").mkdir(parents=True)
    (other / "experts/cartpole/policy.pt").write_bytes(
        (sampled / "experts/cartpole/policy.pt").read_bytes()
    )
    sample_data(task, other, trajectories=3, seed=2)
    at_2 = load_dataset(other / "data/cartpole/demos.npz", task)
    assert rec["returns"][1] == at_2.returns.tolist()
    assert rec["lengths"][1] == at_2.lengths.tolist()
    # asking for more keeps the draws made and adds the next seed's
    again = sample_draws(task, sampled, 3)
    assert again["seeds"] == [1, 2, 3] and again["returns"][:2] == rec["returns"]
    assert sample_draws(task, sampled, 1)["seeds"] == [1, 2, 3]  # fewer asked: none dropped
    table = draws_table(sampled)
    assert list(table["first k"]) == [1, 4, 7, 9] and set(table["draws"]) == {3}  # 9 stored
    assert set(table["paper's dataset"]) == {"—"}  # only the authors' experts made the paper's


def test_draws_of_another_dataset_are_made_again(sampled):
    task = get_task("cartpole")
    sample_draws(task, sampled, 1)
    sample_data(task, sampled, trajectories=3, seed=5, force=True)  # another dataset
    logs: list[str] = []
    rec = sample_draws(task, sampled, 1, log=logs.append)
    assert rec["seeds"] == [6] and rec["dataset"]["seed"] == 5
    assert any("holds draws of another dataset" in m for m in logs)


def test_the_report_flags_draws_of_an_earlier_dataset(sampled):
    task = get_task("cartpole")
    sample_draws(task, sampled, 1)
    meta_path = sampled / "data/cartpole/meta.json"
    meta = json.loads(meta_path.read_text())
    meta["demos_sha256"] = "0" * 64  # as if the dataset were sampled again since
    meta_path.write_text(json.dumps(meta))
    assert all("earlier dataset" in e for e in draws_table(sampled)["experts"])


@pytest.mark.parametrize(("setup", "args", "message"), [
    (None, ["--draws", "0"], "--draws must be positive"),
    (None, [], "no dataset for cartpole"),
    ("expert", [], "is not the expert"),
    ("corrupt", [], "corrupt JSON"),
    ("list", [], "not a record of draws"),
    ("imported", [], "records no pool sampling"),
])  # fmt: skip
def test_draws_bad_input_is_one_line(cartpole_results, setup, args, message):
    d = cartpole_results / "data/cartpole"
    if setup:
        sample_data(get_task("cartpole"), cartpole_results, trajectories=1, force=True)
    if setup == "expert":
        (cartpole_results / "experts/cartpole/policy.pt").write_bytes(b"another expert")
    elif setup == "corrupt":
        (d / "draws.json").write_text("{not json")
    elif setup == "list":
        (d / "draws.json").write_text("[1, 2]")
    elif setup == "imported":
        meta = json.loads((d / "meta.json").read_text())
        meta.pop("sampling")
        (d / "meta.json").write_text(json.dumps(meta))
    elif setup is None and not args:
        (d / "demos.npz").unlink()  # the fixture's dataset has no meta.json either
    result = _invoke("draws", "cartpole", *args, "--results", cartpole_results)
    assert result.exit_code == 1 and message in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1


def test_unknown_task_is_refused(tmp_path):
    result = _invoke("draws", "pong", "--results", tmp_path)
    assert result.exit_code == 1 and "pong" in result.output and "Traceback" not in result.output


def test_draws_of_pairs_only_read_the_returns_the_pairs_keep(sampled, monkeypatch):
    """A dataset committed as pairs alone (Humanoid's) still gives its trajectories' returns."""
    from imitate.stages import demos, draws

    task = get_task("cartpole")
    monkeypatch.setattr(demos, "COMMIT_LIMIT", 0)  # any dataset counts as too large to commit
    data = load_dataset(sampled / "data/cartpole/demos.npz", task)
    demos.write_pairs(sampled / "data/cartpole", task, data)
    (sampled / "data/cartpole/demos.npz").unlink()
    returns, lengths = draws.dataset_returns(sampled, task)
    assert np.array_equal(returns, data.returns) and np.array_equal(lengths, data.lengths)


def test_bc_on_every_draw_is_the_run_imitate_run_makes_on_it_and_resumes(sampled, tmp_path):
    import dataclasses

    from imitate.report.dataset_draws import bc_draws_table
    from imitate.stages.imitation import run

    # the registry's CartPole with BC shortened: the same code path in a tenth of the time
    task = dataclasses.replace(get_task("cartpole"), bc_steps=101, bc_eval_every=50, eval_trajs=4)
    rec = sample_draws(task, sampled, 2, bc=[1], seeds=2)
    assert rec["bc"]["seeds"] == 2 and [len(c) for c in rec["bc"]["cells"]["1"]] == [2, 2]
    other = tmp_path / "other"  # the dataset of draw 2, written by sample-data at its seed
    (other / "experts/cartpole").mkdir(parents=True)
    (other / "experts/cartpole/policy.pt").write_bytes(
        (sampled / "experts/cartpole/policy.pt").read_bytes()
    )
    sample_data(task, other, trajectories=3, seed=2)
    assert rec["bc"]["cells"]["1"][1] == [run(task, "bc", 1, r, other)["mean"] for r in (0, 1)]
    # another draw gets its BC cell; a new size is run on the draws made before (sampled again)
    more = sample_draws(task, sampled, 3, bc=[1, 2], seeds=2)
    assert more["bc"]["cells"]["1"][:2] == rec["bc"]["cells"]["1"]
    assert [len(more["bc"]["cells"][k]) for k in ("1", "2")] == [3, 3]
    assert sample_draws(task, sampled, 3)["bc"] == more["bc"]  # no --bc: the cells are kept
    logs: list[str] = []
    again = sample_draws(task, sampled, 1, log=logs.append, bc=[1], seeds=1)  # another count
    assert any("another BC version or seed count" in m for m in logs)
    assert again["bc"]["seeds"] == 1 and [len(c) for c in again["bc"]["cells"]["1"]] == [1]
    assert len(again["seeds"]) == 3  # BC on the first draw only; the three draws are kept
    # the report: each draw's cell, beside the cell on the dataset itself and the paper's
    table = bc_draws_table(sampled)
    assert list(table["k"]) == [1] and table.iloc[0]["on the dataset (Table 3)"] == "—"
    own = run(task, "bc", 1, 0, sampled)["mean"]
    row = bc_draws_table(sampled).iloc[0]
    means = [c[0] for c in again["bc"]["cells"]["1"]]
    assert row["on the dataset (Table 3)"] == round(own, 2) and row["paper"] == 71.94
    assert row["its share at or below"] == f"{100 * np.mean(np.array(means) <= own):.1f}%"
    assert row["draws' median"] == round(float(np.median(means)), 2)


@pytest.mark.parametrize(("args", "message"), [
    (["--bc", "0"], "--bc must be positive"),
    (["--bc", "x"], "--bc: 'x' is not a number"),
    (["--bc", "4"], "--bc sizes must lie in 1..3"),
    (["--bc", "1", "--seeds", "0"], "--seeds must be positive"),
])  # fmt: skip
def test_draws_bc_bad_input_is_one_line(sampled, args, message):
    result = _invoke("draws", "cartpole", *args, "--results", sampled)
    assert result.exit_code == 1 and message in result.output
    assert "Traceback" not in result.output and len(result.output.strip().splitlines()) == 1
