"""The registry: the paper's tasks, the algorithms, their hyperparameters and reported numbers.

Owns ``tasks`` (one ``Task`` per environment), ``algorithms`` (built-ins and plug-ins),
``config`` (the frozen TRPO/GAIL/sampler configs) and ``paper`` (the appendix's tables).
Imports nothing else of imitate, and neither torch, gymnasium nor mujoco.
"""
