"""Data sets of aorbench: one on-disk form (frames table, belief matrix, manifest) for all sources.

Sources: ``synth`` (fast parametric generator, :mod:`data.synth`), ``rendered`` (pybullet meshes,
:mod:`data.rendered`) and ``germs`` (the real release read from a user folder, :mod:`data.germs`).
:func:`data.registry.load_dataset` is the one entry point that resolves a name to a data set.
"""
