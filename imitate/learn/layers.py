"""The building blocks of every net: the running standardiser, MLPs and their curvature products.

``mlp`` is Ho's ``FeedforwardNet`` of ``fc`` and ``nonlin`` layers (protocol §2): tanh
by default; the authors' HalfCheetah, Hopper and Walker experts use leaky ReLU (slope 0.01,
``policyopt/nn.py``), which ``import-expert`` rebuilds and the paper's expert recipe trains
(``--experts paper-recipe``).  ``ObsMap`` modules
turn today's observation into the one an imported expert was trained on.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import nn

LRELU_SLOPE = 0.01
"""Theano's ``relu(x, 0.01)``: the authors' ``lrelu`` (``policyopt/nn.py``)."""
NONLINS = ("tanh", "lrelu")


class Standardizer(nn.Module):
    """Running count-weighted mean and mean-square; x -> (x - mean) / (std + 1e-6).

    Ho's ``nn.Standardizer`` (protocol §2); until the first update it is the identity.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("meansq", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("shift", torch.zeros(dim))
        self.register_buffer("scale", torch.ones(dim))

    @property
    def std(self) -> torch.Tensor:
        """sqrt(relu(E[x^2] - E[x]^2)), float64."""
        return torch.sqrt(torch.clamp(self.meansq - self.mean**2, min=0.0))

    @torch.no_grad()
    def update(self, x: np.ndarray | torch.Tensor) -> None:
        """Fold a batch ``x: (B, dim)`` into the running statistics."""
        x = torch.as_tensor(np.asarray(x, dtype=np.float64)).reshape(-1, self.dim)
        n = x.shape[0]
        if n == 0:
            return
        total = self.count + n
        self.mean.copy_((self.count * self.mean + x.sum(0)) / total)
        self.meansq.copy_((self.count * self.meansq + (x**2).sum(0)) / total)
        self.count.fill_(total)
        self.shift.copy_(self.mean.float())
        self.scale.copy_((1.0 / (self.std + 1e-6)).float())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Standardise ``x: (B, dim)``."""
        return (x - self.shift) * self.scale


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int, nonlin: str = "tanh") -> nn.Sequential:
    """MLP with Glorot-uniform hidden layers and a zero-initialised output layer (tanh default)."""
    if nonlin not in NONLINS:
        raise ValueError(f"unknown nonlinearity {nonlin!r} (one of {', '.join(NONLINS)})")
    layers: list[nn.Module] = []
    for h in hidden:
        lin = nn.Linear(in_dim, h)
        nn.init.xavier_uniform_(lin.weight)
        nn.init.zeros_(lin.bias)
        layers += [lin, nn.Tanh() if nonlin == "tanh" else nn.LeakyReLU(LRELU_SLOPE)]
        in_dim = h
    out = nn.Linear(in_dim, out_dim)
    nn.init.zeros_(out.weight)
    nn.init.zeros_(out.bias)
    layers.append(out)
    return nn.Sequential(*layers)


def numpy_mlp(
    net: nn.Sequential, norm: Standardizer, obs_map: ObsMap | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """A snapshot of ``obs_map``, ``norm`` then ``net`` as numpy float32 maths (no autograd)."""
    shift = norm.shift.numpy().copy()
    scale = norm.scale.numpy().copy()
    lins = [m for m in net if isinstance(m, nn.Linear)]
    weights = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in lins]
    leaky = any(isinstance(m, nn.LeakyReLU) for m in net)
    mapped = obs_map.numpy if obs_map is not None else None

    def forward(obs: np.ndarray) -> np.ndarray:
        # in place where a result is fresh: the same float32 operations, fewer allocations
        x = obs.astype(np.float32)
        h = np.subtract(mapped(x) if mapped is not None else x, shift)
        h *= scale
        for w, b in weights[:-1]:
            z = h @ w
            z += b
            h = np.where(z > 0, z, np.float32(LRELU_SLOPE) * z) if leaky else np.tanh(z, out=z)
        w, b = weights[-1]
        z = h @ w
        z += b
        return z

    return forward


def mlp_products(
    net: nn.Sequential, x: torch.Tensor
) -> tuple[Callable[[torch.Tensor], torch.Tensor], Callable[[torch.Tensor], torch.Tensor]]:
    """J v and J^T u for the Jacobian J of ``net(x)`` with respect to ``net``'s parameters.

    ``net`` is an ``mlp`` (Linear layers with Tanh or LeakyReLU between); parameter vectors
    are flat in ``net.parameters()`` order.  Written out by hand (forward-mode tangents, then
    backprop) because the Fisher products of TRPO's conjugate gradient are this sandwich
    J^T M J, and autograd's double backward costs several times these few matrix products
    (benchmarks/).
    """
    lins = [m for m in net if isinstance(m, nn.Linear)]
    acts = [m for m in net if not isinstance(m, nn.Linear)]
    leaky = bool(acts) and all(isinstance(m, nn.LeakyReLU) for m in acts)
    if len(lins) != len(acts) + 1 or not (leaky or all(isinstance(m, nn.Tanh) for m in acts)):
        raise TypeError("mlp_products needs a Linear/Tanh or Linear/LeakyReLU network")
    with torch.no_grad():
        ins = [x]  # the input of every linear layer
        if leaky:
            slopes = []
            for lin, act in zip(lins[:-1], acts, strict=True):
                z = torch.addmm(lin.bias, ins[-1], lin.weight.T)
                ins.append(act(z))
                # the derivative at each hidden layer: 1 where z > 0, the slope elsewhere
                slope = z.new_full((), act.negative_slope)
                slopes.append(torch.where(z > 0, z.new_ones(()), slope))
        else:
            for lin in lins[:-1]:
                ins.append(torch.tanh(torch.addmm(lin.bias, ins[-1], lin.weight.T)))
            slopes = [1 - h * h for h in ins[1:]]  # tanh' at each hidden layer
    sizes = [(lin.weight.numel(), lin.bias.numel()) for lin in lins]

    @torch.no_grad()
    def jvp(v: torch.Tensor) -> torch.Tensor:
        off, dh = 0, None
        for i, lin in enumerate(lins):
            nw, nb = sizes[i]
            dw, db = v[off : off + nw].view_as(lin.weight), v[off + nw : off + nw + nb]
            off += nw + nb
            dz = torch.addmm(db, ins[i], dw.T)
            if dh is not None:
                dz = dz.addmm_(dh, lin.weight.T)
            if i < len(slopes):
                dh = dz * slopes[i]
        return dz

    @torch.no_grad()
    def vjp(u: torch.Tensor) -> torch.Tensor:
        grads: list[torch.Tensor] = []
        for i in range(len(lins) - 1, -1, -1):
            grads += [u.sum(0), (u.T @ ins[i]).reshape(-1)]
            if i > 0:
                u = (u @ lins[i].weight) * slopes[i - 1]
        return torch.cat(grads[::-1])

    return jvp, vjp


class ObsMap(nn.Module):
    """Today's observation -> the one an imported expert was trained on (``import-expert``)."""

    name = ""
    in_dim = out_dim = 0

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Map a batch ``(B, in_dim) -> (B, out_dim)``."""
        return torch.as_tensor(self.numpy(obs.numpy()))

    def numpy(self, obs: np.ndarray) -> np.ndarray:
        """The same map in numpy."""
        raise NotImplementedError


class AcrobotAngles(ObsMap):
    """Acrobot-v1's ``cos q1, sin q1, cos q2, sin q2, dq1, dq2`` -> v0's ``q1, q2, dq1, dq2``.

    v0 reported the two angles themselves, wrapped to [-pi, pi]; ``atan2`` recovers them.
    """

    name, in_dim, out_dim = "acrobot-v0", 6, 4

    def numpy(self, obs: np.ndarray) -> np.ndarray:
        """``atan2(sin, cos)`` for each angle; the velocities unchanged."""
        q1 = np.arctan2(obs[:, 1], obs[:, 0])
        q2 = np.arctan2(obs[:, 3], obs[:, 2])
        return np.stack([q1, q2, obs[:, 4], obs[:, 5]], axis=1).astype(obs.dtype)


OBS_MAPS: dict[str, type[ObsMap]] = {AcrobotAngles.name: AcrobotAngles}
