"""The Gymnasium studies' runners: the thesis study on Reacher
(:mod:`~benchmarks.running.gymnasium.thesis_runner`), the validation against Stable-Baselines3
(:mod:`~benchmarks.running.gymnasium.validation_runner`), and what a full replicate runs of both
after the papers' grid (:mod:`~benchmarks.running.gymnasium.studies_runner`). Their definitions are
in :mod:`benchmarks.definitions.gymnasium`; their reports in :mod:`benchmarks.reporting.gymnasium`,
which they never import."""
