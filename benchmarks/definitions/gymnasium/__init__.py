"""The Gymnasium studies' definitions: the thesis study's cells and profiles
(:mod:`~benchmarks.definitions.gymnasium.thesis_definition`) and the validation's cases against
Stable-Baselines3 (:mod:`~benchmarks.definitions.gymnasium.validation_definition`). Pure data: the
runners (:mod:`benchmarks.running.gymnasium`) and the reports (:mod:`benchmarks.reporting.gymnasium`)
read them."""
