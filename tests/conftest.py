import os

import numpy as np
import pytest
import torch

# Every report the tests write (in this process and in the CLI subprocesses, which inherit it)
# bootstraps its intervals over 200 resamples, not 2,000: the same code, a tenth of the time.
os.environ.setdefault("IMITATE_BOOTSTRAP_REPS", "200")


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    torch.set_num_threads(1)


@pytest.fixture
def rng():
    return np.random.default_rng(0)


DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.fixture
def cartpole_results(tmp_path):
    """A results directory holding the committed tiny CartPole expert and its 10-trajectory
    dataset (made by `imitate train-expert cartpole` and `imitate sample-data cartpole`)."""
    import shutil

    (tmp_path / "data/cartpole").mkdir(parents=True)
    (tmp_path / "experts/cartpole").mkdir(parents=True)
    shutil.copy(DATA / "cartpole_demos.npz", tmp_path / "data/cartpole/demos.npz")
    shutil.copy(DATA / "cartpole_expert.pt", tmp_path / "experts/cartpole/policy.pt")
    return tmp_path
