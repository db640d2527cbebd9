"""Where one TRPO iteration's time goes, with the autograd baseline of the CG products beside it.

Usage::

    python benchmarks/breakdown.py [--task cartpole] [--backend gymnasium] [--repeats 20]

One process, one torch thread.  Builds a paper-sized batch (Table 2's pairs per iteration) from a
policy whose obs-norm has seen random-policy data, then times every step of ``trpo.train``'s
iteration on it (sampling, GAIL's reward and discriminator step, V's predictions, GAE, the TRPO
step, the value fit) and, for the conjugate gradient's curvature products, both the closed form
that TRPO uses (``fisher_product`` / ``change_product``) and autograd's double backward
(``trpo.fisher_vector_product``), the way the product was computed before.  Prints
milliseconds (medians); not a test.
"""

from __future__ import annotations

import argparse
import copy
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from imitate.learn.costs import GAILCost
from imitate.learn.nets import ValueNet, make_policy
from imitate.learn.trpo import (
    advantages_and_targets,
    bootstrap_values,
    fisher_vector_product,
    fit_value,
    trpo_step,
)
from imitate.registry.tasks import TASKS
from imitate.sim.samplers import make_sampler
from imitate.stages.imitation import imitation_config
from imitate.store.runs import atomic_write_bytes, git_revision, package_versions


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall milliseconds of ``fn()`` over ``repeats`` calls, after one warm-up call."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="cartpole")
    parser.add_argument("--backend", default="gymnasium")
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--out", type=Path, help="also write the figures to this file")
    args = parser.parse_args()
    torch.set_num_threads(1)
    revision, versions = git_revision(), package_versions()
    task = TASKS[args.task]
    cfg = imitation_config(task)
    sampler = make_sampler(task, backend=args.backend)
    policy = make_policy(task.obs_dim, task.act_dim, task.discrete, cfg.hidden)
    value = ValueNet(task.obs_dim, cfg.hidden)
    warm = sampler.sample(sampler.random_actor(), seed=9, min_steps=cfg.batch_size)
    policy.obsnorm.update(warm.obs)
    cost = GAILCost(warm.obs, warm.acts, task.obs_dim, task.act_dim, task.discrete,
                    task.cuts_off_on_success)  # fmt: skip
    batch = sampler.sample(policy.actor(), seed=1, min_steps=cfg.batch_size)
    rng = np.random.default_rng(0)
    rewards = cost.reward(batch)
    values, last = bootstrap_values(batch, value, task.horizon, cfg)
    adv, targets = advantages_and_targets(batch, rewards, values, last, cfg)
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    p0, v0, c0 = (copy.deepcopy(m.state_dict()) for m in (policy, value, cost.net))

    def policy_step() -> None:
        policy.load_state_dict(p0)
        trpo_step(policy, batch, adv, cfg, rng)

    def value_step() -> None:
        value.load_state_dict(v0)
        fit_value(value, batch.obs, batch.time / task.horizon, targets, cfg, rng)

    def disc_step() -> None:
        cost.net.load_state_dict(c0)
        cost.update(batch, rng)

    r = args.repeats

    def sample() -> None:
        sampler.sample(policy.actor(), seed=1, min_steps=cfg.batch_size)

    def gae() -> None:
        advantages_and_targets(batch, rewards, values, last, cfg)

    rows = [
        ("sample the batch", median_ms(sample, max(3, r // 4))),
        ("GAIL reward", median_ms(lambda: cost.reward(batch), r)),
        ("V predictions", median_ms(lambda: bootstrap_values(batch, value, task.horizon, cfg), r)),
        ("GAE and targets", median_ms(gae, r)),
        ("TRPO policy step", median_ms(policy_step, r)),
        ("value fit", median_ms(value_step, r)),
        ("GAIL discriminator step", median_ms(disc_step, r)),
    ]
    # The products at p0 and v0, built after the steps above (which reload weights in place).
    policy.load_state_dict(p0)
    value.load_state_dict(v0)
    obs = torch.as_tensor(batch.obs)
    sub = torch.as_tensor(rng.integers(0, len(obs), round(cfg.fvp_subsample * len(obs))))
    with torch.no_grad():
        old = policy.dist_params(obs[sub])
    params = list(policy.parameters())
    v = torch.randn(sum(p.numel() for p in params))
    closed = policy.fisher_product(obs[sub], old)
    hessian = fisher_vector_product(policy.kl(old, policy.dist_params(obs[sub])).mean(), params)
    tf = torch.as_tensor(batch.time[sub.numpy()] / task.horizon, dtype=torch.float32)
    vparams = list(value.net.parameters())
    vv = torch.randn(sum(p.numel() for p in vparams))
    with torch.no_grad():
        now = value(obs[sub], tf)
    vclosed = value.change_product(obs[sub], tf)
    vhessian = fisher_vector_product(((value(obs[sub], tf) - now) ** 2).mean(), vparams)
    rows += [
        ("one Fisher product, closed form", median_ms(lambda: closed(v), 5 * r)),
        ("one Fisher product, autograd (baseline)", median_ms(lambda: hessian(v), 5 * r)),
        ("one value product, closed form", median_ms(lambda: vclosed(vv), 5 * r)),
        ("one value product, autograd (baseline)", median_ms(lambda: vhessian(vv), 5 * r)),
    ]
    lines = [
        f"Command: `python benchmarks/breakdown.py --task {args.task} --backend {args.backend} "
        f"--repeats {r}`; medians, milliseconds, one torch thread.",
        f"Versions: {versions}; git revision {revision}.",
        f"Batch: {batch.num_steps} pairs in {len(batch.lengths)} episodes; Fisher subsample "
        f"{len(sub)}. Each TRPO and value step makes 11 products (10 CG iterations and the "
        "step size).",
        "",
        "| step | ms |",
        "|---|---|",
        *[f"| {name} | {ms:.2f} |" for name, ms in rows],
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out:
        atomic_write_bytes(args.out, text.encode())


if __name__ == "__main__":
    main()
