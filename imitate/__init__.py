"""imitate: the experiments of Ho & Ermon (2016), GAIL, on Gymnasium + MuJoCo + PyTorch."""

import os

# One BLAS thread per process, as torch.set_num_threads(1) in every worker: parallelism is across
# runs, and numpy's OpenBLAS would otherwise start a thread per core in each of them.  Read when
# numpy is first imported; an explicit setting wins.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

__version__ = "0.1.0"

from imitate import _moved  # noqa: E402  (after the thread settings: it imports no numpy)

_moved.install()
