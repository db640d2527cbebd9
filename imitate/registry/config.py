"""Hyperparameters as frozen dataclasses, with the paper code's defaults (protocol §2-3).

Nothing here is filled in at run time; derived quantities are properties.  The stages build a
config from the task registry and record it, whole, in each run's ``config.json``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from typing import Any

NONLINS = ("tanh", "lrelu")
"""Hidden nonlinearities: ``learn.layers.mlp``'s (kept here so the registry imports no torch)."""


@dataclass(frozen=True, slots=True)
class TRPOConfig:
    """TRPO with the paper's value-function trust region (protocol §2, 3, 8)."""

    iterations: int = 301
    """Iterations 0..iterations-1 (Ho's ``--max_iter``)."""
    batch_size: int = 5000
    """Complete trajectories are sampled until at least this many pairs (``--min_total_sa``)."""
    hidden: tuple[int, ...] = (100, 100)
    """Policy and value hidden layers, tanh (protocol §2)."""
    gamma: float = 0.995
    """Discount (``--discount``; App. B)."""
    lam: float = 0.97
    """GAE lambda (``--lam``; App. B)."""
    max_kl: float = 0.01
    """Policy trust region, mean KL(old || new) (``--policy_max_kl``)."""
    cg_damping: float = 0.1
    """Damping added to the Fisher-vector product (``--policy_cg_damping``)."""
    cg_iters: int = 10
    """Conjugate-gradient iterations (``optim.py:92``)."""
    fvp_subsample: float = 0.1
    """Fraction of the batch, drawn with replacement, for Fisher products (``optim.py:112``)."""
    ls_accept_ratio: float = 0.1
    """Line search accepts when improvement >= ratio x linear prediction (``optim.py:99``)."""
    ls_shrink: float = 0.5
    """Line-search step shrink factor."""
    ls_max_backtracks: int = 10
    """Line-search tries."""
    kl_wall: float = 2.0
    """The objective counts as -inf once KL > kl_wall x max_kl."""
    vf_max_kl: float = 0.01
    """Value trust region: mean squared change of standardised predictions (``--vf_max_kl``)."""
    vf_cg_damping: float = 0.1
    """Value CG damping (``--vf_cg_damping``)."""
    causal_entropy: float = 0.0
    """Causal-entropy weight: reward bonus -lambda log pi(a|s) (``--policy_ent_reg``)."""
    bootstrap_truncation: bool = False
    """Bootstrap V at the episode cap; the paper treats the cap as terminal (``rl.py:247``)."""
    nonlin: str = "tanh"
    """Policy and value hidden nonlinearity: tanh, or ``lrelu`` (slope 0.01), the authors'
    HalfCheetah, Hopper and Walker experts' (``--policy_hidden_spec``; protocol §8)."""
    max_traj_len: int = 0
    """Episode cap while training (``run_rl_mj.py --max_traj_len``); 0: the task's horizon.
    V's time input stays t / the task's horizon (``ValueFunc``'s ``time_scale``), and the
    evaluation runs on the task's horizon."""

    def __post_init__(self) -> None:
        if self.iterations <= 0:
            raise ValueError(f"iterations must be positive, got {self.iterations}")
        if self.batch_size <= 0:
            raise ValueError(f"batch size must be positive, got {self.batch_size}")
        if not 0 < self.fvp_subsample <= 1:
            raise ValueError(f"fvp_subsample must be in (0, 1], got {self.fvp_subsample}")
        if self.max_kl <= 0 or self.vf_max_kl <= 0:
            raise ValueError("max_kl and vf_max_kl must be positive")
        if self.causal_entropy < 0:
            raise ValueError(f"causal entropy weight must be >= 0, got {self.causal_entropy}")
        if any(h <= 0 for h in self.hidden):
            raise ValueError(f"hidden layer widths must be positive, got {list(self.hidden)}")
        if not (0 <= self.gamma <= 1 and 0 <= self.lam <= 1):
            raise ValueError(f"gamma and lam must be in [0, 1], got {self.gamma} and {self.lam}")
        if self.nonlin not in NONLINS:
            raise ValueError(f"unknown nonlinearity {self.nonlin!r} (one of {', '.join(NONLINS)})")
        if self.max_traj_len < 0:
            raise ValueError(f"max_traj_len must be >= 0 (0: the task's), got {self.max_traj_len}")

    @property
    def env_steps(self) -> int:
        """Nominal env-step budget (the sampler overshoots slightly to finish trajectories)."""
        return self.iterations * self.batch_size


BACKENDS = ("gymnasium", "envpool")
SAMPLER_KEYS = ("backend", "num_envs")
"""``SamplerConfig``'s fields, which configs of older revisions kept inside ``trpo``."""


@dataclass(frozen=True, slots=True)
class SamplerConfig:
    """How a run's episodes are simulated; recorded as ``sampler`` in ``config.json``.

    Not a hyperparameter of any algorithm, but it shapes the numbers: each env has its own
    reset seeds, so the same seed with another ``num_envs`` gives other trajectories.
    """

    backend: str = "gymnasium"
    """Simulator backend: ``gymnasium`` or ``envpool`` (optional extra)."""
    num_envs: int = 16
    """Environments stepped together; one policy forward serves all of them."""

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"unknown backend {self.backend!r}; choose gymnasium or envpool")
        if self.num_envs <= 0:
            raise ValueError(f"num_envs must be positive, got {self.num_envs}")


def default_num_envs(backend: str, mujoco: bool) -> int:
    """Envs per sampler: 16, or 32 for EnvPool on classic control.

    An EnvPool step call has a fixed cost of tens of microseconds, many classic-control steps'
    worth, so more envs amortise it; but the pool steps every env, also those whose episode is
    not needed for the batch.  Measured here (5,000-pair batches, one thread): 16 -> 32 -> 64
    envs gave 69k -> 91k -> 73k steps/s on Acrobot and 88k -> 100k -> 58k on MountainCar.
    """
    return 32 if backend == "envpool" and not mujoco else 16


def split_sampler(trpo: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """A stored ``trpo`` dict without the sampler fields older revisions kept in it, and those.

    Configs and checkpoints written of older revisions hold ``backend`` and ``num_envs`` inside
    ``trpo``; newer ones record them apart, as ``sampler``.
    """
    rest = {k: v for k, v in trpo.items() if k not in SAMPLER_KEYS}
    return rest, {k: trpo[k] for k in SAMPLER_KEYS if k in trpo}


@dataclass(frozen=True, slots=True)
class GAILConfig:
    """GAIL's discriminator (protocol §4; Ho's ``TransitionClassifier``)."""

    hidden: tuple[int, ...] = (100, 100)
    """Hidden layers, tanh (``--reward_hidden_spec``)."""
    lr: float = 0.01
    """Adam learning rate, one full-batch step per iteration (``--reward_lr``)."""
    ent_reg: float = 0.001
    """Bonus on the outputs' Bernoulli entropy (``--reward_ent_reg_weight``; not in the paper)."""


def with_algo_defaults(config: dict[str, Any]) -> dict[str, Any]:
    """A stored run config with the algorithm's config filled in where it predates recording it.

    GAIL runs record ``gail`` (``GAILConfig``) in newer revisions; older ones ran the defaults.
    """
    if config.get("algo") == "gail":
        return {**config, "gail": {**json.loads(json.dumps(to_dict(GAILConfig()))),
                                   **(config.get("gail") or {})}}  # fmt: skip
    return config


def with_trpo_defaults(trpo: dict[str, Any]) -> dict[str, Any]:
    """A stored TRPO config with fields added since it was written set to their defaults.

    Lets results of an older revision count as the same experiment when the only difference is
    a field that did not exist then (so it could only have had its default behaviour).
    """
    return {**json.loads(json.dumps(to_dict(TRPOConfig()))), **split_sampler(trpo)[0]}


def to_dict(cfg: Any) -> dict[str, Any]:
    """A JSON-ready dict of a config dataclass (tuples become lists)."""
    return dataclasses.asdict(cfg)


def apply_overrides(cfg: Any, overrides: list[str]) -> Any:
    """Apply ``key=value`` strings to a frozen config with ``dataclasses.replace``.

    The value is parsed with the field's current type, so ``max_kl=0.02`` gives a float.
    """
    changes: dict[str, Any] = {}
    fields = {f.name: f for f in dataclasses.fields(cfg)}
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip().removeprefix("trpo.")
        if not sep or key not in fields:
            raise ValueError(
                f"bad override {item!r}; expected KEY=VALUE with KEY in {list(fields)}"
            )
        current = getattr(cfg, key)
        try:
            if isinstance(current, bool):
                if raw.lower() not in ("true", "false", "1", "0"):
                    raise ValueError(raw)
                value: Any = raw.lower() in ("true", "1")
            elif isinstance(current, tuple):
                value = tuple(int(x) for x in raw.split(",") if x)
            else:
                value = type(current)(raw)
        except ValueError:
            raise ValueError(f"bad value in override {item!r}") from None
        if isinstance(value, float) and not math.isfinite(value):  # nan passes every range check
            raise ValueError(f"bad value in override {item!r}: not a finite number")
        changes[key] = value
    return dataclasses.replace(cfg, **changes)
