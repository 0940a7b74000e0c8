"""The harness (docs/design.md section 5, with a picture of its layers).

Shared definitions:

- :mod:`benchmarks.definitions.catalog`: the one registry: learning methods and baselines behind one interface;
- :mod:`benchmarks.definitions.profiles`: ``smoke`` / ``quick`` / ``paper`` (budgets, seeds, arms, starts);
- :mod:`benchmarks.definitions.studies`: every figure of the papers as a named study of (method, variant).

The results seam, :mod:`benchmarks.store.results`: the one module that writes and reads stored runs.

The running wing (:mod:`benchmarks.running`: ``grid``, ``executors``) with its commands
``python -m benchmarks.replicate`` and ``python -m benchmarks.ablation``; the reporting wing
(:mod:`benchmarks.reporting`: ``stats``, ``claims``, ``tables``, ``figures``, ``dataset_summary``)
with its commands ``python -m benchmarks.report`` and ``python -m benchmarks.compare``. The
reporting wing never imports the running wing (an import-linter contract, ``tox -e lint``).
"""
