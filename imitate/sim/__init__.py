"""The simulation: Gymnasium envs, the byte-identical fast step, the samplers, EnvPool.

Owns turning an ``Actor`` (observations -> actions) into batches of transitions.
May import ``imitate.registry`` and ``imitate.store``.
"""
