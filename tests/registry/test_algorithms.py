"""bring your own method; a plug-in runs on the paper's protocol and gets a column."""

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry import algorithms
from imitate.registry.tasks import TASKS
from imitate.report import writer as report
from imitate.sim.rollout import Batch
from imitate.stages import imitation

PLUGIN = "examples.state_only:StateOnlyGAIL"
runner = CliRunner()


def test_plugin_runs_in_run_all_and_gets_a_table3_column(cartpole_results, monkeypatch):
    monkeypatch.chdir(cartpole_results.parent)  # a user's plug-in lives next to them
    monkeypatch.syspath_prepend(str(__import__("pathlib").Path(__file__).parents[2]))
    result = runner.invoke(app, ["run-all", "--tasks", "cartpole", "--algos", f"gail,{PLUGIN}",
                                 "--preset", "smoke", "--jobs", "1", "--results",
                                 str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 0, result.output
    run = cartpole_results / "runs-smoke/cartpole/stateonly/trajs-10/seed-0"
    cfg = json.loads((run / "config.json").read_text())
    assert (cfg["algo"], cfg["algo_ref"], cfg["algo_version"]) == ("stateonly", PLUGIN, 1)
    assert "disc_acc_expert" in (run / "progress.csv").read_text().splitlines()[0]
    report.write_report(cartpole_results, cartpole_results / "rep", "runs-smoke")
    wide = (cartpole_results / "rep/table3_layout.csv").read_text().splitlines()
    assert "stateonly (ours)" in wide[0] and "stateonly (paper)" in wide[0]
    row = next(line for line in wide if line.startswith("cartpole,10,"))
    assert "—" in row  # no paper number for a plug-in
    # Done is done: a second sweep reruns nothing
    again = runner.invoke(
        app,
        [
            "run-all",
            "--tasks",
            "cartpole",
            "--algos",
            PLUGIN,
            "--preset",
            "smoke",
            "--dry-run",
            "--results",
            str(cartpole_results),
        ],
    )
    assert "total: 2 done, 0 stale" in again.output, again.output


def test_entry_points_name_plugins(monkeypatch):
    monkeypatch.setattr(algorithms, "_entry_points", lambda: {"stateonly": PLUGIN})
    spec = algorithms.resolve("stateonly")
    assert (spec.name, spec.trainer, spec.in_paper, spec.version) == ("stateonly", "trpo", False, 1)
    assert algorithms.resolve("gail").factory == "imitate.learn.costs:GAILCost.for_task"


@pytest.mark.parametrize(("ref", "match"), [
    ("nosuchmodule:X", "cannot import 'nosuchmodule'"),
    ("imitate.learn.costs:NoSuch", "has no 'NoSuch'"),
    ("imitate.learn.costs:EnvReward",
     "cannot build imitate.learn.costs:EnvReward as CLASS(task, demos"),
    ("imitate.learn.costs:LinearCost", "needs a class attribute `name`"),
    ("fancy", "unknown algorithm 'fancy'"),
])  # fmt: skip
def test_bad_algorithm_names_are_one_line(cartpole_results, ref, match):
    result = runner.invoke(app, ["run", ref, "cartpole", "--trajectories", "1", "--results",
                                 str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 1 and "Traceback" not in result.output
    lines = [x for x in result.output.splitlines() if x.strip()]
    assert len(lines) == 1 and match in lines[0], result.output


def test_batch_next_obs_by_hand():
    obs = np.arange(5, dtype=np.float32).reshape(5, 1)
    b = Batch(
        obs,
        np.zeros(5, np.int64),
        np.zeros(5),
        np.array([0, 1, 2, 0, 1]),
        np.array([3, 2]),
        np.array([True, False]),
        np.array([[30.0], [40.0]], np.float32),
    )
    assert b.next_obs[:, 0].tolist() == [1.0, 2.0, 30.0, 4.0, 40.0]


def test_a_learner_that_asks_gets_the_policys_log_probs(cartpole_results, monkeypatch):
    seen = []

    class Spy:
        name = "spy"
        needs_log_prob = True

        def __init__(self, task, demos, seed):
            pass

        def reward(self, batch):
            seen.append(batch.policy_logp)
            return np.zeros(batch.num_steps)

        def update(self, batch, rng):
            return {}

        def state_dict(self):
            return {}

        def load_state_dict(self, state):
            pass

    import sys
    import types

    mod = types.ModuleType("spy_plugin")
    mod.Spy = Spy
    monkeypatch.setitem(sys.modules, "spy_plugin", mod)
    imitation.run(TASKS["cartpole"], "spy_plugin:Spy", 1, 0, cartpole_results, iterations=2,
                  batch_size=300)  # fmt: skip
    assert len(seen) >= 2 and all(p is not None and (p <= 0).all() for p in seen)  # log probs


def test_two_methods_with_one_name_are_refused(cartpole_results, monkeypatch, tmp_path):
    monkeypatch.syspath_prepend(str(__import__("pathlib").Path(__file__).parents[2]))
    (tmp_path / "twin.py").write_text(
        "from examples.state_only import StateOnlyGAIL\n\n\n"
        "class Twin(StateOnlyGAIL):\n    name = 'stateonly'\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    result = runner.invoke(app, ["run-all", "--tasks", "cartpole", "--algos",
                                 f"{PLUGIN},twin:Twin", "--preset", "smoke", "--dry-run",
                                 "--results", str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert "are both named 'stateonly'" in result.output
    monkeypatch.setattr(algorithms, "_entry_points", lambda: {"stateonly": PLUGIN})
    with pytest.raises(algorithms.UnknownAlgorithm, match="like the installed plug-in"):
        algorithms.resolve("twin:Twin")


def test_a_plugin_is_known_by_its_name_and_version_not_its_module(cartpole_results, monkeypatch,
                                                                   tmp_path):  # fmt: skip
    monkeypatch.syspath_prepend(str(__import__("pathlib").Path(__file__).parents[2]))
    first = imitation.run(TASKS["cartpole"], PLUGIN, 1, 0, cartpole_results, 2, 500)
    (tmp_path / "moved.py").write_text("from examples.state_only import StateOnlyGAIL\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    again = imitation.run(TASKS["cartpole"], "moved:StateOnlyGAIL", 1, 0, cartpole_results, 2, 500)
    assert again.get("reused") and again["returns"] == first["returns"]


PLUGIN_SRC = """
import numpy as np
from examples.state_only import StateOnlyGAIL


class NaNOnce(StateOnlyGAIL):
    name = "nanonce"

    def reward(self, batch):
        r = super().reward(batch)
        r[3] = np.nan  # one NaN a batch: TRPO's step would silently do nothing
        return r


class Column(StateOnlyGAIL):
    name = "column"

    def reward(self, batch):
        return super().reward(batch)[:, None]


class Lazy:
    name = "lazy"

    def __init__(self, task, demos, seed):
        pass

    def reward(self, batch):
        return np.zeros(batch.num_steps)
"""


@pytest.mark.parametrize(("cls", "message"), [
    ("NaNOnce", "bad:NaNOnce: reward() returned 1 non-finite values (the first at pair 3: nan)"),
    ("Column", "bad:Column: reward() returned shape (519, 1) for a batch of 519 pairs; it must "
               "be (519,)"),
])  # fmt: skip
def test_a_plugins_bad_reward_stops_its_run_in_one_line(cartpole_results, monkeypatch, tmp_path,
                                                         cls, message):  # fmt: skip
    monkeypatch.syspath_prepend(str(__import__("pathlib").Path(__file__).parents[2]))
    (tmp_path / "bad.py").write_text(PLUGIN_SRC)
    monkeypatch.syspath_prepend(str(tmp_path))
    args = ["run", f"bad:{cls}", "cartpole", "--trajectories", "1", "--iterations", "2",
            "--batch-size", "500", "--results", str(cartpole_results)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 1 and "Traceback" not in result.output
    assert message in result.output
    out = cartpole_results / f"runs/cartpole/{cls.lower()}/trajs-1/seed-0"
    assert not (out / "eval.json").exists()
    failed = json.loads((out / "failed.json").read_text())
    assert message in failed["error"] and "Traceback" in failed["traceback"]


def test_a_plugin_missing_part_of_the_protocol_is_refused_before_it_runs(
    cartpole_results, monkeypatch, tmp_path
):
    (tmp_path / "bad.py").write_text(PLUGIN_SRC)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.syspath_prepend(str(__import__("pathlib").Path(__file__).parents[2]))
    result = runner.invoke(app, ["run", "bad:Lazy", "cartpole", "--trajectories", "1",
                                 "--results", str(cartpole_results)])  # fmt: skip
    assert result.exit_code == 1 and "Traceback" not in result.output
    lines = result.output.splitlines()
    assert "bad:Lazy does not implement the cost-learner protocol" in lines[0]
    assert [x.strip() for x in lines[1:]] == [
        "it has no update(batch, rng)", "it has no state_dict()", "it has no load_state_dict(state)"
    ]  # fmt: skip
    assert not (cartpole_results / "runs/cartpole/lazy").exists()
