"""The files: run directories, atomic writes, provenance, lineage, sweep records and timings.

Owns where everything lives under ``results/`` and how it is written and read back.
May import ``imitate.registry``; never torch, gymnasium or mujoco at module level.
"""
