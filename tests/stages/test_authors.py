"""The authors' experts, imported: our policy computes what their snapshot computes."""

import json

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from imitate.cli.app import app
from imitate.registry.authors import AUTHORS_EXPERTS, ho2016_file
from imitate.registry.tasks import TASKS
from imitate.sim.envs import make_env
from imitate.stages.authors import fold_zeros, load_authors_policy, read_snapshot

runner = CliRunner()
MUJOCO = {"hopper", "walker", "ant", "halfcheetah", "reacher"}


def _reference(task: str, obs: np.ndarray) -> np.ndarray:
    """The snapshot evaluated in plain float64 numpy on the old observation, read straight
    from the h5 (the authors' layout: x -> (x - mean) / (std + 1e-6) -> fc/nonlin -> out)."""
    spec = AUTHORS_EXPERTS[task]
    if task == "ant":  # Ant-v1: six always-zero world-body contact forces at index 27
        obs = np.concatenate([obs[:, :27], np.zeros((len(obs), 6)), obs[:, 27:]], axis=1)
    if task == "reacher":  # Reacher-v1: the fingertip-to-target vector had a z component, 0
        obs = np.concatenate([obs, np.zeros((len(obs), 1))], axis=1)
    if task == "acrobot":  # Acrobot-v0 saw the angles, not their cos and sin
        obs = np.stack([np.arctan2(obs[:, 1], obs[:, 0]), np.arctan2(obs[:, 3], obs[:, 2]),
                        obs[:, 4], obs[:, 5]], axis=1)  # fmt: skip
    with h5py.File(ho2016_file("expert_policies", spec.file), "r") as f:
        layers = json.loads(json.loads(f.attrs["args"])["policy_hidden_spec"])
        root = f["snapshots"][spec.snapshot]
        g = root["GaussianPolicy"] if "GaussianPolicy" in root else root["GibbsPolicy"]
        mean = g["obsnorm/Standardizer/mean_1_D"][...]
        std = np.sqrt(np.maximum(g["obsnorm/Standardizer/meansq_1_D"][...] - mean**2, 0))
        h = (obs - mean) / (std + 1e-6)
        for i, layer in enumerate(layers):
            if layer["type"] == "fc":
                a = g[f"hidden/FeedforwardNet/layer_{i}/AffineLayer"]
                h = h @ a["W"][...] + a["b"][...]
            elif layer["func"] == "tanh":
                h = np.tanh(h)
            else:  # theano's relu(x, 0.01)
                h = np.where(h > 0, h, 0.01 * h)
        return h @ g["out/AffineLayer/W"][...] + g["out/AffineLayer/b"][...]


def _real_observations(task: str, policy, n: int = 300) -> np.ndarray:
    """Observations of ``n`` steps in today's env, acting by the imported expert (stochastic)."""
    env = make_env(TASKS[task])
    rng = np.random.default_rng(0)
    act = policy.actor(deterministic=False)
    obs, _ = env.reset(seed=0)
    seen = []
    while len(seen) < n:
        seen.append(obs)
        obs, _, term, trunc, _ = env.step(act(obs[None].astype(np.float64), rng)[0])
        if term or trunc:
            obs, _ = env.reset()
    return np.asarray(seen, dtype=np.float64)


@pytest.mark.parametrize("task", [
    pytest.param(t, marks=pytest.mark.mujoco) if t in MUJOCO else t for t in AUTHORS_EXPERTS
])  # fmt: skip
def test_imported_expert_computes_the_snapshots_actions(task):
    torch.set_num_threads(1)
    policy = load_authors_policy(TASKS[task])
    obs = _real_observations(task, policy)
    ref = _reference(task, obs)
    with torch.no_grad():
        params = policy.dist_params(torch.as_tensor(obs, dtype=torch.float32)).double().numpy()
    scale = np.abs(ref).max() + 1.0
    if policy.discrete:  # the logits up to a constant: compare log-softmax
        ref = ref - np.log(np.exp(ref - ref.max(1, keepdims=True)).sum(1, keepdims=True)) \
            - ref.max(1, keepdims=True)  # fmt: skip
        np.testing.assert_allclose(params, ref, atol=2e-4 * scale)
        det = policy.actor(deterministic=True)(obs, np.random.default_rng(0))
        assert (det == ref.argmax(1)).mean() > 0.99  # ties within float32 may differ
    else:
        k = policy.act_dim
        np.testing.assert_allclose(params[:, :k], ref, atol=2e-4 * scale)
        np.testing.assert_allclose(policy.actor(deterministic=True)(obs, None), ref,
                                   atol=2e-4 * scale)  # fmt: skip
        with h5py.File(ho2016_file("expert_policies", AUTHORS_EXPERTS[task].file), "r") as f:
            g = f["snapshots"][AUTHORS_EXPERTS[task].snapshot]["GaussianPolicy"]
            np.testing.assert_allclose(params[0, k:], g["logstdevs_1_Da"][0], rtol=1e-6)


def test_folding_zeros_is_exact_in_float64():
    spec = AUTHORS_EXPERTS["ant"]
    snap = read_snapshot(ho2016_file("expert_policies", spec.file), spec.snapshot)
    folded = fold_zeros(snap, 27, 6)
    x = np.random.default_rng(0).normal(size=(50, 105))
    full = np.concatenate([x[:, :27], np.zeros((50, 6)), x[:, 27:]], axis=1)

    def first_layer(s, v):
        std = np.sqrt(np.maximum(s["meansq"] - s["mean"] ** 2, 0))
        w, b = s["hidden"][0]
        return ((v - s["mean"]) / (std + 1e-6)) @ w + b

    np.testing.assert_allclose(first_layer(folded, x), first_layer(snap, full), rtol=1e-12,
                               atol=1e-10)  # fmt: skip


def test_import_expert_cli_writes_a_scored_expert_apart_from_ours(tmp_path):
    result = runner.invoke(app, ["import-expert", "cartpole", "--results", str(tmp_path),
                                 "--episodes", "5"])  # fmt: skip
    assert result.exit_code == 0, result.output
    out = tmp_path / "authors/experts/cartpole"
    record = json.loads((out / "eval.json").read_text())
    assert record["episodes"] == 5 and record["mean"] == 200.0  # the authors' CartPole balances
    assert record["stochastic"]["episodes"] == 5
    config = json.loads((out / "config.json").read_text())
    assert config["source"] == "authors" and len(config["snapshot"]["sha256"]) == 64
    assert not (tmp_path / "experts").exists()  # nothing of ours is touched
    result = runner.invoke(app, ["evaluate", "cartpole", "--experts", "authors", "--results",
                                 str(tmp_path), "--episodes", "3"])  # fmt: skip
    assert result.exit_code == 0 and '"mean": 200.0' in result.output


@pytest.mark.parametrize(("args", "message"), [
    (["import-expert", "humanoid"], "no authors' expert for humanoid"),
    (["import-expert", "nosuch"], "unknown task"),
    (["import-expert", "cartpole", "--episodes", "0"], "--episodes"),
    (["evaluate", "cartpole", "--experts", "theirs"], "unknown expert source 'theirs'"),
])  # fmt: skip
def test_import_expert_bad_input_is_one_line(tmp_path, args, message):
    result = runner.invoke(app, [*args, "--results", str(tmp_path)])
    assert result.exit_code == 1
    assert message in result.output and "Traceback" not in result.output


def test_a_corrupt_snapshot_is_one_line(tmp_path):
    from imitate.store.runs import ImitateError

    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(ImitateError, match="not a readable authors' snapshot"):
        read_snapshot(bad, "iter0000100")


def test_run_all_on_the_authors_experts_keeps_its_own_tree(tmp_path):
    result = runner.invoke(app, ["run-all", "--experts", "authors", "--tasks", "cartpole",
                                 "--algos", "bc", "--preset", "smoke", "--jobs", "1",
                                 "--no-report", "--results", str(tmp_path)])  # fmt: skip
    assert result.exit_code == 0, result.output
    root = tmp_path / "authors"
    assert json.loads((root / "experts/cartpole/config.json").read_text())["source"] == "authors"
    meta = json.loads((root / "data/cartpole/meta.json").read_text())
    assert meta["expert"].endswith("authors/experts/cartpole/policy.pt")
    assert (root / "runs-smoke/cartpole/bc/trajs-10/seed-0/eval.json").is_file()
    assert not (tmp_path / "experts").exists() and not (tmp_path / "runs-smoke").exists()
    refused = runner.invoke(app, ["run-all", "--experts", "authors", "--tasks", "cartpole,humanoid",
                                  "--preset", "smoke", "--results", str(tmp_path)])  # fmt: skip
    assert refused.exit_code == 1 and "no authors' expert for humanoid" in refused.output
