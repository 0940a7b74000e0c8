"""The definitions: what a grid is made of, and nothing that trains or reports.

- :mod:`~benchmarks.definitions.catalog`: the one registry: learning methods and baselines behind one
  interface;
- :mod:`~benchmarks.definitions.settings`: the settings a study varies (protocol, state, budget);
- :mod:`~benchmarks.definitions.studies`: every figure of the papers as a named study of (method, variant);
- :mod:`~benchmarks.definitions.profiles`: ``smoke`` / ``quick`` / ``paper`` (budgets, seeds, arms, starts);
- :mod:`~benchmarks.definitions.gymnasium`: the Gymnasium studies' definitions (the thesis's cells, the
  validation's cases).

Every other package of the harness imports these; they import only the core, the methods (through
the catalog) and each other.
"""
