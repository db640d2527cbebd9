"""The sweep: the grid of jobs, their state (done, stale, pending), executors and ``run-all``.

Executors (a local process pool, Ray) live here and nowhere else.
May import the stages and every layer below them.
"""
