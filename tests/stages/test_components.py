"""A return split into the env's reward terms, and how far the actions go past their bounds."""

import json

import numpy as np
import pytest

from imitate.registry.tasks import TASKS
from imitate.report.components import components_table
from imitate.stages.components import components, write_components
from imitate.store.runs import ImitateError


class Constant:
    """A policy that always acts ``value`` in every component."""

    def __init__(self, value: float, dim: int):
        self.value, self.dim = value, dim

    def actor(self, deterministic: bool = False):
        return lambda obs, rng: np.full((len(obs), self.dim), self.value)


@pytest.mark.mujoco
@pytest.mark.parametrize(("value", "outside"), [(0.0, 0.0), (2.0, 1.0), (0.5, 0.0)])
def test_the_terms_add_up_to_the_return_and_bounds_are_counted(value, outside):
    task = TASKS["hopper"]
    rec = components(task, Constant(value, task.act_dim), episodes=2, seed=0, deterministic=True)
    assert set(rec["terms"]) == {"reward_forward", "reward_ctrl", "reward_survive"}
    for i in range(2):  # Hopper-v5: r = forward + survive + ctrl, step by step
        total = sum(rec["terms"][k][i] for k in rec["terms"])
        assert total == pytest.approx(rec["returns"][i], abs=1e-9)
    assert rec["outside_bounds"] == outside and rec["mean_abs_action"] == pytest.approx(value)
    # ctrl cost is 1e-3 * sum(a^2) per step, charged on the action as given
    assert rec["terms"]["reward_ctrl"][0] == pytest.approx(-1e-3 * 3 * value**2 * rec["lengths"][0])


def test_a_classic_task_has_no_terms_to_split():
    with pytest.raises(ImitateError, match="no reward terms"):
        components(TASKS["cartpole"], Constant(0, 1), 1, 0, True)


def test_the_report_table_sets_gail_beside_its_expert(tmp_path):
    rec = {"episodes": 2, "returns": [10.0, 20.0], "lengths": [5, 5], "outside_bounds": 0.25,
           "mean_abs_action": 0.5, "terms": {"reward_forward": [12.0, 22.0],
                                              "reward_ctrl": [-2.0, -2.0]}}  # fmt: skip
    write_components(tmp_path / "experts/halfcheetah", rec)
    write_components(tmp_path / "runs/halfcheetah/gail/trajs-25/seed-0", rec)
    write_components(tmp_path / "runs/halfcheetah/gail/trajs-4/seed-0", rec)
    (tmp_path / "authors/experts/halfcheetah").mkdir(parents=True)
    (tmp_path / "authors/experts/halfcheetah/components.json").write_text(json.dumps(rec))
    table = components_table(tmp_path)
    assert list(table.policy) == ["expert (stochastic)", "GAIL k=4", "GAIL k=25",
                                  "expert (stochastic)"]  # fmt: skip
    assert list(table.experts) == ["ours", "ours", "ours", "authors'"]
    first = table.iloc[0]
    assert (first["return"], first["forward"], first["ctrl"], first["contact"]) == (
        "15", "17", "-2", "—")  # fmt: skip
    assert first["outside bounds"] == "25%" and first["mean |a|"] == "0.50"


@pytest.mark.parametrize(("args", "message"), [
    (["components", "hopper", "--trajectories", "4"], "--trajectories goes with --algo"),
    (["components", "hopper", "--algo", "gail"], "--algo needs --trajectories"),
    (["components", "hopper", "--episodes", "0"], "--episodes"),
])  # fmt: skip
def test_components_bad_input_is_one_line(tmp_path, args, message):
    from typer.testing import CliRunner

    from imitate.cli.app import app

    result = CliRunner().invoke(app, [*args, "--results", str(tmp_path)])
    assert result.exit_code == 1 and message in result.output and "Traceback" not in result.output


@pytest.mark.mujoco
def test_every_finished_mujoco_run_records_its_components(tmp_path):
    from imitate.stages.imitation import COMPONENT_EPISODES, _record_components

    _record_components(tmp_path / "hopper", TASKS["hopper"], Constant(0.1, 3), 0)
    rec = json.loads((tmp_path / "hopper/components.json").read_text())
    assert rec["episodes"] == COMPONENT_EPISODES and rec["deterministic"]
    assert "git_revision" in rec and "reward_forward" in rec["terms"]
    _record_components(tmp_path / "cartpole", TASKS["cartpole"], Constant(0, 1), 0)
    assert not (tmp_path / "cartpole").exists()  # classic control: no reward terms
