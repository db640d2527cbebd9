"""What a sampler calls to act: observations and an RNG in, actions out."""

from collections.abc import Callable

import numpy as np

Actor = Callable[[np.ndarray, np.random.Generator], np.ndarray]
"""A numpy function ``obs (N, obs_dim) -> actions`` for the sampler's hot loop."""
