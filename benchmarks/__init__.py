"""The harness (DESIGN.md section 5): the grid of runs, profiles, studies, the results store,
executors, and the command lines ``python -m benchmarks.replicate`` and
``python -m benchmarks.ablation``.

- :mod:`benchmarks.results`: one verified folder per run, tidy tables of all runs;
- :mod:`benchmarks.profiles`: ``smoke`` / ``quick`` / ``paper`` (budgets, seeds, arms, starts);
- :mod:`benchmarks.catalog`: learning methods and baselines behind one method interface;
- :mod:`benchmarks.studies`: every figure of the papers as a named study of (method, variant);
- :mod:`benchmarks.running.grid`: studies x profile x seeds x arms -> resolved, validated runs;
- :mod:`benchmarks.running.executors`: train + evaluate one run (a worker), local pool or Ray.
"""
