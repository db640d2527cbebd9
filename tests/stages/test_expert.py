"""Stage 1 end to end: learning, files, determinism, resuming."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.config import TRPOConfig
from imitate.registry.tasks import TASKS
from imitate.sim.rollout import Sampler, evaluate
from imitate.stages.expert import expert_config, load_policy, train_expert
from imitate.store.runs import ImitateError


def test_cartpole_expert_learns_to_balance(tmp_path):
    # GIVEN the paper's classic-control expert TRPO, WHEN trained for 30 of its 101 iterations,
    # THEN the deterministic policy balances for the full 200 steps (CartPole-v0 solved: 195).
    record = train_expert(TASKS["cartpole"], tmp_path, seed=0, iterations=30)
    assert record["mean"] >= 195
    assert len(record["returns"]) == 50
    progress = (tmp_path / "experts/cartpole/progress.csv").read_text().splitlines()
    first, last = (float(line.split(",")[3]) for line in (progress[1], progress[-1]))
    assert last > 4 * first  # the training return climbed from the random policy's ~20


@pytest.mark.mujoco
def test_hopper_run_writes_every_file(tmp_path):
    task = TASKS["hopper"]
    train_expert(task, tmp_path, seed=0, iterations=2, batch_size=1500)
    out = tmp_path / "experts/hopper"
    for name in ("config.json", "progress.csv", "timing.csv", "policy.pt", "eval.json"):
        assert (out / name).stat().st_size > 0, name
    config = json.loads((out / "config.json").read_text())
    assert config["task"] == "hopper" and config["seed"] == 0
    assert config["trpo"]["iterations"] == 2 and config["trpo"]["batch_size"] == 1500
    assert {"git_revision", "versions"} <= set(config) and "torch" in config["versions"]
    assert len((out / "progress.csv").read_text().splitlines()) == 3
    record = json.loads((out / "eval.json").read_text())
    assert len(record["returns"]) == 50 and np.isclose(record["mean"], np.mean(record["returns"]))
    # policy.pt alone is enough to evaluate: no training state needed.
    policy, name = load_policy(out / "policy.pt", task)
    again = evaluate(Sampler(task), policy.actor(deterministic=True), 50, seed=0)
    assert name == "hopper" and np.allclose(again.returns, record["returns"])


def test_same_seed_gives_identical_progress(tmp_path):
    for d in ("a", "b"):
        train_expert(TASKS["cartpole"], tmp_path / d, seed=5, iterations=3)
    a, b = ((tmp_path / d / "experts/cartpole/progress.csv").read_text() for d in ("a", "b"))
    assert a == b and len(a.splitlines()) == 4


@pytest.mark.parametrize("backend", ["gymnasium", "envpool"])
def test_resuming_from_a_checkpoint_equals_an_uninterrupted_run(tmp_path, backend):
    # EnvPool also sizes its pool from the last batch's mean length, restored on resume.
    if backend == "envpool":
        pytest.importorskip("envpool")  # an optional extra, like tests/test_envpool.py's
    task, kw = TASKS["acrobot"], {"seed": 2, "batch_size": 1000, "backend": backend}
    train_expert(task, tmp_path / "full", iterations=4, **kw)
    train_expert(task, tmp_path / "part", iterations=2, **kw)
    train_expert(task, tmp_path / "part", iterations=4, **kw)  # resumes at 2
    full, part = (tmp_path / d / "experts/acrobot" for d in ("full", "part"))
    assert (full / "progress.csv").read_text() == (part / "progress.csv").read_text()
    pa, _ = load_policy(full / "policy.pt")
    pb, _ = load_policy(part / "policy.pt")
    for x, y in zip(pa.state_dict().values(), pb.state_dict().values(), strict=True):
        assert torch.equal(x, y)


def test_a_checkpoint_from_of_older_revisions_resumes(tmp_path):
    # Checkpoints written of older revisions (the committed Humanoid expert's among them) keep
    # `backend` and `num_envs` inside `trpo`; they resume as if written today, and one of
    # another number of envs is refused.
    task, kw = TASKS["cartpole"], {"seed": 1, "batch_size": 1000}
    train_expert(task, tmp_path / "full", iterations=3, **kw)
    train_expert(task, tmp_path / "part", iterations=2, **kw)
    ckpt = tmp_path / "part/experts/cartpole/checkpoint.pt"
    blob = torch.load(ckpt, weights_only=False)
    blob["trpo"].update(blob.pop("sampler"))
    assert blob["trpo"]["num_envs"] == 16 and blob["trpo"]["backend"] == "gymnasium"
    torch.save({**blob, "trpo": {**blob["trpo"], "num_envs": 8}}, tmp_path / "other.pt")
    torch.save(blob, ckpt)
    train_expert(task, tmp_path / "part", iterations=3, **kw)  # resumes at 2
    full, part = (tmp_path / d / "experts/cartpole" for d in ("full", "part"))
    assert (full / "progress.csv").read_text() == (part / "progress.csv").read_text()
    (tmp_path / "other.pt").replace(ckpt)
    (part / "eval.json").unlink()
    with pytest.raises(ImitateError, match="another config"):
        train_expert(task, tmp_path / "part", iterations=4, **kw)


def test_kill_9_then_rerun_resumes_and_matches(tmp_path):
    cmd = [sys.executable, "-m", "imitate", "train-expert", "cartpole", "--iterations", "12",
           "--batch-size", "2000", "--seed", "1"]  # fmt: skip
    subprocess.run([*cmd, "--results", str(tmp_path / "ref")], check=True, capture_output=True)
    out = tmp_path / "killed"
    proc = subprocess.Popen([*cmd, "--results", str(out)], stderr=subprocess.DEVNULL)
    progress = out / "experts/cartpole/progress.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if progress.exists() and len(progress.read_text().splitlines()) >= 4:
            break
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "experts/cartpole/eval.json").exists()
    subprocess.run([*cmd, "--results", str(out)], check=True, capture_output=True)
    ref = tmp_path / "ref/experts/cartpole"
    for name in ("progress.csv", "eval.json"):
        a, b = (ref / name).read_text(), (out / "experts/cartpole" / name).read_text()
        if name == "eval.json":
            a, b = (json.loads(x)["returns"] for x in (a, b))
        assert a == b, name
    assert not list(out.rglob("*.tmp"))


def test_finished_expert_is_skipped(tmp_path):
    first = train_expert(TASKS["cartpole"], tmp_path, seed=0, iterations=2)
    mtime = Path(tmp_path / "experts/cartpole/policy.pt").stat().st_mtime_ns
    again = train_expert(TASKS["cartpole"], tmp_path, seed=0, iterations=2)
    assert again.pop("reused") is True and again == first
    assert Path(tmp_path / "experts/cartpole/policy.pt").stat().st_mtime_ns == mtime


def test_runs_of_older_revisions_still_count_as_done(tmp_path):
    # A finished run written before a config field existed (here: `backend`, when `num_envs`
    # still lived in `trpo`, as of older revisions) is the same experiment when the field's
    # default is what ran; so is one whose registry copy differs.
    train_expert(TASKS["cartpole"], tmp_path, seed=0, iterations=2)
    path = tmp_path / "experts/cartpole/config.json"
    config = json.loads(path.read_text())
    assert config.pop("sampler") == {"backend": "gymnasium", "num_envs": 16}
    config["trpo"]["num_envs"] = 16
    config["task_spec"].pop("paper_pairs")
    path.write_text(json.dumps(config))
    assert train_expert(TASKS["cartpole"], tmp_path, seed=0, iterations=2).get("reused")
    assert not train_expert(TASKS["cartpole"], tmp_path, seed=0, iterations=3).get("reused")


def test_ctrl_c_stops_cleanly_and_the_rerun_resumes(tmp_path):
    cmd = [sys.executable, "-m", "imitate", "train-expert", "cartpole", "--iterations", "40",
           "--batch-size", "2000", "--results", str(tmp_path)]  # fmt: skip

    # A parent started in the background may ignore SIGINT, and children inherit that; give the
    # child the default disposition, so Python turns Ctrl-C into KeyboardInterrupt as in a shell.
    def default_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint)
    progress = tmp_path / "experts/cartpole/progress.csv"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if progress.exists() and len(progress.read_text().splitlines()) >= 3:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "Traceback" not in err
    assert "interrupted; rerun the same command to resume" in err
    done = len(progress.read_text().splitlines()) - 1
    assert 2 <= done < 40 and not (tmp_path / "experts/cartpole/eval.json").exists()
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "cartpole expert" in out.stdout
    rows = progress.read_text().splitlines()
    assert len(rows) == 41 and [r.split(",")[0] for r in rows[1:]] == [str(i) for i in range(40)]


def test_a_run_resumed_at_another_revision_records_both(tmp_path, monkeypatch):
    import imitate.stages.harness as expert  # run_trpo records the provenance

    task = TASKS["cartpole"]
    monkeypatch.setattr(expert, "provenance", lambda: {"git_revision": "aaa", "versions": {}})
    train_expert(task, tmp_path, seed=1, iterations=2, batch_size=500)
    out = tmp_path / "experts/cartpole"
    assert json.loads((out / "config.json").read_text())["trained_by"] == [
        {"git_revision": "aaa", "from_iteration": 0, "versions": {}}
    ]
    monkeypatch.setattr(expert, "provenance", lambda: {"git_revision": "bbb", "versions": {}})
    train_expert(task, tmp_path, seed=1, iterations=3, batch_size=500)  # resumes at 2
    config = json.loads((out / "config.json").read_text())
    assert config["git_revision"] == "bbb"
    assert config["trained_by"] == [
        {"git_revision": "aaa", "from_iteration": 0, "versions": {}},
        {"git_revision": "bbb", "from_iteration": 2, "versions": {}},
    ]


def test_the_lineage_survives_a_lost_or_restored_config(tmp_path, monkeypatch):
    import imitate.stages.harness as harness

    task = TASKS["cartpole"]
    out = tmp_path / "experts/cartpole"
    for rev, iterations in (("aaa", 2), ("bbb", 3)):
        monkeypatch.setattr(
            harness, "provenance", lambda r=rev: {"git_revision": r, "versions": {}}
        )
        train_expert(task, tmp_path, seed=1, iterations=iterations, batch_size=500)
        if rev == "aaa":
            older = (out / "config.json").read_text()
    # config.json restored to its copy from before the resume at bbb (a checkout, a backup),
    # then lost outright: the checkpoint keeps the lineage of the rows it holds
    expected = [{"git_revision": "aaa", "from_iteration": 0, "versions": {}},
                {"git_revision": "bbb", "from_iteration": 2, "versions": {}},
                {"git_revision": "ccc", "from_iteration": 3, "versions": {}}]  # fmt: skip
    for damage, iterations in (("restored", 4), ("lost", 5)):
        if damage == "restored":
            (out / "config.json").write_text(older)
        else:
            (out / "config.json").unlink()
        monkeypatch.setattr(harness, "provenance", lambda: {"git_revision": "ccc", "versions": {}})
        train_expert(task, tmp_path, seed=1, iterations=iterations, batch_size=500)
        assert json.loads((out / "config.json").read_text())["trained_by"] == expected, damage


def test_a_run_resumed_under_other_versions_records_them_and_warns(tmp_path, monkeypatch, capsys):
    import imitate.stages.harness as harness

    task = TASKS["cartpole"]
    old = {"torch": "2.13.0+cpu", "mujoco": "4.0.1", "cpu": "Xeon", "platform": "Linux-6.1"}
    new = {**old, "mujoco": "4.1.0", "platform": "Linux-6.18"}
    monkeypatch.setattr(harness, "provenance", lambda: {"git_revision": "aaa", "versions": old})
    train_expert(task, tmp_path, seed=1, iterations=2, batch_size=500)
    # the same versions but another kernel: not a new entry, no warning
    kernel = {**old, "platform": "Linux-6.18"}
    monkeypatch.setattr(harness, "provenance", lambda: {"git_revision": "aaa", "versions": kernel})
    train_expert(task, tmp_path, seed=1, iterations=3, batch_size=500)
    assert "warning" not in capsys.readouterr().err
    monkeypatch.setattr(harness, "provenance", lambda: {"git_revision": "aaa", "versions": new})
    train_expert(task, tmp_path, seed=1, iterations=4, batch_size=500)  # resumes at 3
    err = capsys.readouterr().err
    assert "resumes at iteration 3 under other versions (mujoco 4.0.1 -> 4.1.0)" in err
    # resumed again under the new versions: that change was reported at iteration 3 already
    train_expert(task, tmp_path, seed=1, iterations=5, batch_size=500)  # resumes at 4
    assert "warning" not in capsys.readouterr().err
    config = json.loads((tmp_path / "experts/cartpole/config.json").read_text())
    assert config["trained_by"] == [
        {"git_revision": "aaa", "from_iteration": 0, "versions": old},
        {"git_revision": "aaa", "from_iteration": 3, "versions": new},
    ]


def test_an_entry_from_before_versions_per_entry_takes_the_configs(tmp_path):
    from imitate.store.lineage import trained_by
    from imitate.store.runs import write_json

    cfg = tmp_path / "config.json"
    v = {"mujoco": "4.0.1"}
    write_json(cfg, {"git_revision": "aaa", "versions": v,
                     "trained_by": [{"git_revision": "aaa", "from_iteration": 0}]})  # fmt: skip
    same = trained_by(cfg, {"git_revision": "aaa", "versions": v}, 5)
    assert same == [{"git_revision": "aaa", "from_iteration": 0, "versions": v}]
    other = trained_by(cfg, {"git_revision": "aaa", "versions": {"mujoco": "4.1.0"}}, 5)
    assert [t["from_iteration"] for t in other] == [0, 5]


def test_a_version_the_earlier_stretch_did_not_record_is_not_a_change(capsys):
    from imitate.store.lineage import warn_if_versions_changed

    # runs started before the CPU was recorded: their first stretch has no "cpu"
    before = {"git_revision": "aaa", "from_iteration": 0, "versions": {"mujoco": "4.0.1"}}
    now = {"mujoco": "4.0.1", "cpu": "Xeon"}
    warn_if_versions_changed([before, {"from_iteration": 70, "versions": now}], "gail hopper")
    assert capsys.readouterr().err == ""
    # ...but a recorded difference beside it still is one
    moved = {"from_iteration": 70, "versions": {**now, "mujoco": "4.1.0"}}
    warn_if_versions_changed([before, moved], "gail hopper")
    err = capsys.readouterr().err
    assert "(mujoco 4.0.1 -> 4.1.0)" in err and "cpu" not in err


def test_a_resume_on_another_microarchitecture_of_one_model_name_is_a_change(tmp_path, capsys):
    from imitate.store.lineage import trained_by, warn_if_versions_changed

    # two "AMD EPYC" machines (family 25 models 1 and 17) gave other bytes
    zen3 = {"cpu": "AMD EPYC", "cpu_id": "25/1 avx2", "mujoco": "4.0.1"}
    cfg = tmp_path / "config.json"
    cfg.write_text(json.dumps({"trained_by": [
        {"git_revision": "aaa", "from_iteration": 0, "versions": zen3}]}))  # fmt: skip
    zen4 = {"git_revision": "aaa", "versions": zen3 | {"cpu_id": "25/17 avx512f"}}
    history = trained_by(cfg, zen4, 303)
    assert [h["from_iteration"] for h in history] == [0, 303]
    warn_if_versions_changed(history, "gail hopper", 303)
    assert "(cpu_id 25/1 avx2 -> 25/17 avx512f)" in capsys.readouterr().err
    # an entry from before cpu_id was recorded is unknown there, not a change
    old = {"cpu": "AMD EPYC", "mujoco": "4.0.1"}
    cfg.write_text(json.dumps({"trained_by": [
        {"git_revision": "aaa", "from_iteration": 0, "versions": old}]}))  # fmt: skip
    assert [h["from_iteration"] for h in trained_by(cfg, zen4, 303)] == [0]


def test_a_run_resumed_on_another_cpu_says_so_where_its_lineage_is_shown():
    from imitate.store.lineage import describe

    xeon = {"cpu": "Intel Xeon", "mujoco": "4.0.1", "platform": "v2633"}
    history = [
        {"git_revision": "161413a8b9", "from_iteration": 0, "versions": xeon},
        # a new revision on the same machine (the kernel's name is not a numeric version)
        {"git_revision": "3c741185cc", "from_iteration": 51, "versions": xeon | {"platform": "x"}},
        {"git_revision": "3b38e34fb9", "from_iteration": 380, "versions": xeon | {"cpu": "EPYC"}},
    ]
    assert describe(history) == (
        "161413a from 0, 3c74118 from 51, 3b38e34 from 380 [cpu Intel Xeon -> EPYC]"
    )
    assert describe(history[:2], "{rev} (from {it})") == "161413a (from 0), 3c74118 (from 51)"
    # entries from before revisions were recorded are left out; no history is an empty string
    assert describe([{"from_iteration": 0}, history[0]]) == "161413a from 0"
    assert describe([]) == ""


# The authors' expert recipe: a third expert source (--experts paper-recipe).

runner = CliRunner()


def _one_line_error(args, match):
    result = runner.invoke(app, args)
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 1 and "Traceback" not in result.output, result.output
    assert len(lines) == 1 and lines[0].startswith("error:") and match in lines[0], result.output


def test_the_recipe_is_the_authors_expert_settings_and_ours_are_untouched():
    # protocol §8: 1x50 leaky-ReLU nets, GAE lambda .98, 2000-step episodes, iter500/iter480
    cfg = expert_config(TASKS["halfcheetah"], recipe="paper")
    assert (cfg.hidden, cfg.nonlin, cfg.lam, cfg.max_traj_len) == ((50,), "lrelu", 0.98, 2000)
    assert (cfg.iterations, cfg.batch_size, cfg.gamma, cfg.max_kl) == (501, 50000, 0.995, 0.01)
    assert (cfg.cg_damping, cfg.vf_cg_damping) == (0.1, 0.1)
    assert expert_config(TASKS["hopper"], recipe="paper").iterations == 501
    assert expert_config(TASKS["walker"], recipe="paper").iterations == 481
    # the command line's budget still wins over the recipe's
    assert expert_config(TASKS["walker"], 3, 2000, recipe="paper").iterations == 3
    assert expert_config(TASKS["halfcheetah"]) == TRPOConfig(
        iterations=501, batch_size=50000, hidden=(64, 64), lam=0.97, cg_damping=0.1,
        vf_cg_damping=0.1)  # fmt: skip
    with pytest.raises(ValueError, match="ant has no paper recipe"):
        expert_config(TASKS["ant"], recipe="paper")
    with pytest.raises(ValueError, match="unknown expert recipe"):
        expert_config(TASKS["hopper"], recipe="v0")


def test_a_leaky_relu_expert_learns_to_balance(tmp_path):
    # GIVEN the recipe's nets (1x50 leaky ReLU, policy and value) on CartPole, WHEN trained by
    # the same TRPO with its closed-form curvature products, THEN it learns as the tanh one does
    record = train_expert(TASKS["cartpole"], tmp_path, seed=0, iterations=30,
                          overrides=["nonlin=lrelu", "hidden=50"])  # fmt: skip
    assert record["mean"] >= 195
    progress = (tmp_path / "experts/cartpole/progress.csv").read_text().splitlines()
    first, last = (float(line.split(",")[3]) for line in (progress[1], progress[-1]))
    assert last > 4 * first
    policy, _ = load_policy(tmp_path / "experts/cartpole/policy.pt", TASKS["cartpole"])
    assert policy.nonlin == "lrelu" and policy.hidden == (50,)


@pytest.mark.mujoco
def test_train_expert_paper_recipe_trains_on_2000_step_episodes_in_its_own_tree(tmp_path):
    result = runner.invoke(app, ["train-expert", "halfcheetah", "--experts", "paper-recipe",
                                 "--iterations", "1", "--batch-size", "3000",
                                 "--results", str(tmp_path)])  # fmt: skip
    assert result.exit_code == 0, result.output
    out = tmp_path / "paper-recipe/experts/halfcheetah"
    assert not (tmp_path / "experts").exists()  # ours untouched
    config = json.loads((out / "config.json").read_text())
    trpo = config["trpo"]
    assert (trpo["hidden"], trpo["nonlin"], trpo["max_traj_len"], trpo["lam"]) == (
        [50], "lrelu", 2000, 0.98)  # fmt: skip
    # HalfCheetah never terminates: every training episode runs to the recipe's 2000 steps...
    row = (out / "progress.csv").read_text().splitlines()
    header = row[0].split(",")
    assert float(row[1].split(",")[header.index("length_mean")]) == 2000
    # ...and the evaluation to the task's 1000 (today's env, as the authors sampled their data)
    record = json.loads((out / "eval.json").read_text())
    assert len(record["returns"]) == 50 and set(record["lengths"]) == {1000}
    policy, _ = load_policy(out / "policy.pt", TASKS["halfcheetah"])
    assert policy.nonlin == "lrelu" and np.isfinite(record["mean"])


def test_run_all_dry_run_plans_the_recipe_expert_at_its_iterations(tmp_path):
    # our Walker expert's measured pace (20,000 env steps/s) prices the recipe's
    (tmp_path / "experts/walker").mkdir(parents=True)
    (tmp_path / "experts/walker/timing.csv").write_text(
        "iter,sample_s,update_s,steps_per_s\n0,1,1,20000\n"
    )
    result = runner.invoke(app, ["run-all", "--experts", "paper-recipe", "--tasks", "walker",
                                 "--algos", "bc", "--preset", "paper", "--dry-run",
                                 "--results", str(tmp_path)])  # fmt: skip
    assert result.exit_code == 0, result.output
    row = next(line for line in result.output.splitlines() if line.startswith("walker  ")
               and " expert " in line)  # fmt: skip
    assert f"{481 * 50000:,}" in row  # the recipe's 481 iterations, not the registry's
    assert row.split()[-1] == f"{481 * 50000 / 20000 / 3600:.1f}"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["train-expert", "ant", "--experts", "paper-recipe"], "ant has no paper recipe"),
        (["train-expert", "cartpole", "--experts", "authors"], "imitate import-expert cartpole"),
        (["run-all", "--experts", "paper-recipe", "--tasks", "hopper,ant", "--dry-run"],
         "ant has no paper recipe"),
        (["train-expert", "hopper", "--set", "nonlin=relu"], "unknown nonlinearity 'relu'"),
        (["train-expert", "hopper", "--set", "max_traj_len=-5"], "max_traj_len must be >= 0"),
        (["train-expert", "hopper", "--experts", "theirs"], "unknown expert source 'theirs'"),
    ],
)  # fmt: skip
def test_recipe_bad_input_is_one_line(tmp_path, args, message):
    _one_line_error([*args, "--results", str(tmp_path)], message)


def test_the_report_sets_the_three_experts_side_by_side(tmp_path):
    from imitate.report.components import recipe_table
    from imitate.stages.components import write_components

    def expert(tree, det, stoch, outside, trpo=None):
        out = tmp_path / tree / "experts/halfcheetah"
        out.mkdir(parents=True)
        (out / "eval.json").write_text(json.dumps({"mean": det, "std": 100.0}))
        write_components(out, {"episodes": 5, "deterministic": False, "returns": [stoch] * 5,
                               "lengths": [1000] * 5, "terms": {}, "outside_bounds": outside,
                               "mean_abs_action": 0.7})  # fmt: skip
        if trpo is not None:
            (out / "config.json").write_text(json.dumps({"trpo": trpo}))

    assert recipe_table(tmp_path).empty  # no paper-recipe expert yet: no rows
    expert("", 5000.0, 4700.0, 0.37, {"hidden": [64, 64]})
    expert("authors", 4500.0, 3960.0, 0.27)
    expert("paper-recipe", 4000.0, 3600.0, 0.30, {"hidden": [50], "nonlin": "lrelu"})
    table = recipe_table(tmp_path)
    assert list(table.expert) == ["ours", "authors'", "paper recipe"]
    assert list(table.net) == ["64-64 tanh", "50 lrelu", "50 lrelu"]
    assert list(table.deterministic) == ["5,000 ± 100", "4,500 ± 100", "4,000 ± 100"]
    assert list(table.kept) == ["94%", "88%", "90%"]
    assert list(table["outside bounds"]) == ["37%", "27%", "30%"]


@pytest.mark.mujoco
def test_the_pipeline_on_paper_recipe_experts_reaches_the_report(cartpole_results):
    # GIVEN a recipe expert, its dataset, a BC run and its expert's components (tiny budgets),
    # WHEN the report is written, THEN it has Table 3 on those experts and the recipe table
    tree = ["--experts", "paper-recipe", "--results", str(cartpole_results)]
    for args in (["train-expert", "halfcheetah", "--iterations", "1", "--batch-size", "2000"],
                 ["sample-data", "halfcheetah", "--trajectories", "4"],
                 ["run", "bc", "halfcheetah", "--trajectories", "4", "--iterations", "20"],
                 ["components", "halfcheetah", "--episodes", "1"]):  # fmt: skip
        result = runner.invoke(app, [*args, *tree])
        assert result.exit_code == 0, (args, result.output)
    assert not (cartpole_results / "experts/halfcheetah").exists()  # ours untouched
    result = runner.invoke(app, ["report", "--results", str(cartpole_results)])
    assert result.exit_code == 0, result.output
    readme = (cartpole_results / "report/README.md").read_text()
    assert "## Table 3 on our experts at the authors' recipe" in readme
    assert "| halfcheetah | 4 | bc |" in readme
    assert "| halfcheetah | paper recipe | 50 lrelu |" in readme
    assert (cartpole_results / "report/expert_recipes.csv").is_file()
