"""The models and the learning: nets, TRPO and its maths, the cost learners, BC.

No file I/O: algorithms receive objects and report through a ``log`` callback.
May import ``imitate.registry``, ``imitate.store`` and ``imitate.sim``.
"""
