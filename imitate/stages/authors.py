"""Stage 1 from the authors' snapshots: ``imitate import-expert TASK`` (openai/imitation, MIT).

A snapshot (``ho2016/README.md``) is an observation standardiser, ``fc`` layers with tanh or
leaky ReLU, an output layer and, for a Gaussian policy, log-stds, all float64.  We rebuild it as
one of our policies that computes the same actions on today's observation:
- values the old observation had and today's lacks are always 0 (Ant-v1's world-body contact
  forces, Reacher-v1's fingertip-to-target z); their standardised constant folds into the first
  layer's bias, so the policy takes today's observation as it is;
- Acrobot-v0 saw the angles, v1 sees their cos and sin: an ``ObsMap`` turns them back.

The imported expert goes to ``results/authors/experts/TASK/`` with a ``config.json`` naming
its origin and an ``eval.json`` of 50 deterministic episodes (and 50 stochastic ones, the way
its dataset is sampled), so that every later stage uses it as it uses ours.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch

from imitate.learn.nets import Policy, make_policy
from imitate.registry.authors import AUTHORS_EXPERTS, AuthorsExpert, ho2016_file, source_results
from imitate.registry.tasks import Task
from imitate.sim.rollout import evaluate
from imitate.sim.samplers import make_sampler
from imitate.stages.harness import evaluation, save_policy
from imitate.store.runs import ImitateError, expert_dir, file_sha256, provenance, write_json

SOURCE = "openai/imitation@8a2ed905e2ac54bda0f71e5ee364e90568e6d031"
"""Where the shipped snapshots were copied from, unchanged (``ho2016/README.md``)."""


def authors_expert(task: Task) -> AuthorsExpert:
    """The task's ``AUTHORS_EXPERTS`` entry, or one line naming the tasks that have one."""
    if task.name not in AUTHORS_EXPERTS:
        raise ImitateError(
            f"no authors' expert for {task.name} (the authors published one for "
            f"{', '.join(AUTHORS_EXPERTS)}); use --experts ours"
        )
    return AUTHORS_EXPERTS[task.name]


def read_snapshot(path: Path, snapshot: str) -> dict[str, Any]:
    """The arrays and net spec of one snapshot, float64, in the file's own observation space."""
    import h5py

    try:
        with h5py.File(path, "r") as f:
            spec = json.loads(json.loads(f.attrs["args"])["policy_hidden_spec"])
            root = f["snapshots"][snapshot]
            kind = "GaussianPolicy" if "GaussianPolicy" in root else "GibbsPolicy"
            g = root[kind]
            norm = g["obsnorm/Standardizer"]
            fcs = [i for i, layer in enumerate(spec) if layer["type"] == "fc"]
            nonlins = {layer["func"] for layer in spec if layer["type"] == "nonlin"}
            hidden = [
                (np.asarray(g[f"hidden/FeedforwardNet/layer_{i}/AffineLayer/W"], np.float64),
                 np.asarray(g[f"hidden/FeedforwardNet/layer_{i}/AffineLayer/b"], np.float64)[0])
                for i in fcs
            ]  # fmt: skip
            snap = {
                "discrete": kind == "GibbsPolicy",
                "nonlin": nonlins.pop() if len(nonlins) == 1 else None,
                "mean": np.asarray(norm["mean_1_D"], np.float64)[0],
                "meansq": np.asarray(norm["meansq_1_D"], np.float64)[0],
                "count": float(np.asarray(norm["count"])),
                "hidden": hidden,
                "out": (np.asarray(g["out/AffineLayer/W"], np.float64),
                        np.asarray(g["out/AffineLayer/b"], np.float64)[0]),
                "log_std": (np.asarray(g["logstdevs_1_Da"], np.float64)[0]
                            if kind == "GaussianPolicy" else None),
            }  # fmt: skip
    except (OSError, KeyError, ValueError, TypeError) as e:
        raise ImitateError(f"{path} is not a readable authors' snapshot {snapshot}: {e}") from None
    if snap["nonlin"] not in ("tanh", "lrelu"):
        raise ImitateError(f"{path}: unsupported nonlinearity in {spec}")
    return snap


def fold_zeros(snap: dict[str, Any], at: int, n: int) -> dict[str, Any]:
    """The snapshot without inputs ``at .. at+n-1``, which are always 0 in the old observation.

    Their standardised value ``(0 - mean) / (std + 1e-6)`` is a constant, so its product with the
    first layer's rows for them moves into that layer's bias; the rest is unchanged.
    """
    keep = np.r_[0:at, at + n : len(snap["mean"])]
    std = np.sqrt(np.maximum(snap["meansq"] - snap["mean"] ** 2, 0.0))
    z = (0.0 - snap["mean"][at : at + n]) / (std[at : at + n] + 1e-6)
    (w, b), rest = snap["hidden"][0], snap["hidden"][1:]
    return {
        **snap,
        "mean": snap["mean"][keep],
        "meansq": snap["meansq"][keep],
        "hidden": [(w[keep], b + z @ w[at : at + n]), *rest],
    }


def to_policy(snap: dict[str, Any], task: Task, obs_map: str | None = None) -> Policy:
    """One of our policies computing the snapshot's actions (float32, as every policy of ours)."""
    hidden = tuple(w.shape[1] for w, _ in snap["hidden"])
    policy = make_policy(task.obs_dim, task.act_dim, snap["discrete"], hidden, snap["nonlin"],
                         obs_map)  # fmt: skip
    norm = policy.obsnorm
    if len(snap["mean"]) != norm.dim or snap["out"][0].shape[1] != task.act_dim:
        raise ImitateError(
            f"the authors' {task.name} expert takes {len(snap['mean'])} observation values and "
            f"gives {snap['out'][0].shape[1]} actions; {task.env_id} needs {norm.dim} and "
            f"{task.act_dim}"
        )
    with torch.no_grad():
        norm.count.fill_(snap["count"])
        norm.mean.copy_(torch.from_numpy(snap["mean"]))
        norm.meansq.copy_(torch.from_numpy(snap["meansq"]))
        norm.shift.copy_(norm.mean.float())
        norm.scale.copy_((1.0 / (norm.std + 1e-6)).float())
        lins = [m for m in policy.net if isinstance(m, torch.nn.Linear)]
        for lin, (w, b) in zip(lins, [*snap["hidden"], snap["out"]], strict=True):
            lin.weight.copy_(torch.from_numpy(w.T))
            lin.bias.copy_(torch.from_numpy(b))
        if snap["log_std"] is not None:
            policy.log_std.copy_(torch.from_numpy(snap["log_std"]))
    return policy


def load_authors_policy(task: Task) -> Policy:
    """The authors' expert for ``task`` as our policy, from the shipped snapshot."""
    spec = authors_expert(task)
    path = ho2016_file("expert_policies", spec.file)
    snap = read_snapshot(path, spec.snapshot)
    if spec.zeros_at is not None:
        snap = fold_zeros(snap, spec.zeros_at, spec.zeros)
    return to_policy(snap, task, spec.obs_map)


def import_expert(
    task: Task, results: Path, force: bool = False, episodes: int = 50, seed: int = 0
) -> dict[str, Any]:
    """Write the authors' expert to ``results/authors/experts/TASK/``; returns its eval record.

    Skips an expert already imported (``eval.json`` present) unless ``force``.
    """
    spec = authors_expert(task)
    out = expert_dir(source_results(results, "authors"), task.name)
    if (out / "eval.json").exists() and not force:
        return json.loads((out / "eval.json").read_text())
    torch.set_num_threads(1)
    policy = load_authors_policy(task)
    path = ho2016_file("expert_policies", spec.file)
    write_json(out / "config.json", {
        "task": task.name, "algo": "expert", "source": "authors", "seed": seed,
        "env_id": task.env_id, "trained_on": spec.trained_on,
        "snapshot": {"file": f"ho2016/expert_policies/{spec.file}", "iteration": spec.snapshot,
                     "sha256": file_sha256(path), "origin": SOURCE},
        "observation": {"zeros_at": spec.zeros_at, "zeros": spec.zeros, "map": spec.obs_map},
        **provenance(),
    })  # fmt: skip
    save_policy(out / "policy.pt", policy, task)
    sampler = make_sampler(task)
    det = evaluate(sampler, policy.actor(deterministic=True), episodes, seed)
    sto = evaluate(sampler, policy.actor(deterministic=False), episodes, seed)
    record = evaluation(det.returns, det.lengths, stochastic=evaluation(sto.returns, sto.lengths))
    write_json(out / "eval.json", record)
    return record
