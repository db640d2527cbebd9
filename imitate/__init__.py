"""imitate: the experiments of Ho & Ermon (2016), GAIL, on Gymnasium + MuJoCo + PyTorch."""

__version__ = "0.1.0"
