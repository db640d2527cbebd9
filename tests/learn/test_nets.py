"""learn/nets.py: a policy's standardiser sees the observation its net sees."""

import numpy as np
import torch

from imitate.learn.layers import AcrobotAngles
from imitate.learn.nets import make_policy


def test_the_standardiser_is_fitted_to_the_mapped_observation(rng):
    q = rng.uniform(-np.pi, np.pi, (64, 2))
    v = rng.standard_normal((64, 2))
    obs = np.column_stack([np.cos(q[:, 0]), np.sin(q[:, 0]), np.cos(q[:, 1]), np.sin(q[:, 1]),
                           v]).astype(np.float32)  # fmt: skip
    mapped = make_policy(6, 3, True, obs_map="acrobot-v0")
    mapped.update_obsnorm(obs)
    angles = AcrobotAngles().numpy(obs).astype(np.float64)
    assert mapped.obsnorm.mean.shape == (4,)
    np.testing.assert_allclose(mapped.obsnorm.mean.numpy(), angles.mean(0), rtol=1e-12)
    np.testing.assert_allclose(mapped.obsnorm.mean.numpy()[:2], q.mean(0), atol=1e-6)
    # without a map it is the standardiser's own update, bit for bit
    plain, direct = make_policy(6, 3, True), make_policy(6, 3, True)
    plain.update_obsnorm(obs)
    direct.obsnorm.update(obs)
    for a, b in zip(plain.obsnorm.state_dict().values(), direct.obsnorm.state_dict().values(),
                    strict=True):  # fmt: skip
        assert torch.equal(a, b)
