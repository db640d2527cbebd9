"""The pipeline's stages: the run harness and its live display, then expert, dataset, imitation.

Only stages write artifacts; a stage may use an earlier stage's loader.
May import every layer below: ``registry``, ``store``, ``sim``, ``learn``.
"""
