"""The running wing: turn studies x a profile into runs (:mod:`~benchmarks.running.grid`) and train
and evaluate each one (:mod:`~benchmarks.running.executors`, a local process pool or Ray). The
commands ``python -m benchmarks.replicate`` and ``python -m benchmarks.ablation`` drive it; what it
produces is written through :mod:`benchmarks.store.results`, the one results seam."""
