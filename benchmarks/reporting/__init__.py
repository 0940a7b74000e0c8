"""The reporting wing: everything the report computes from stored runs, read through
:mod:`benchmarks.store.results`. It never imports the running wing (:mod:`benchmarks.running`).

- :mod:`~benchmarks.reporting.stats`: pure functions on arrays (t-intervals, IQM, verdicts);
- :mod:`~benchmarks.reporting.claims`: the papers' claims and their evaluation;
- :mod:`~benchmarks.reporting.tables`: Markdown / CSV / LaTeX tables;
- :mod:`~benchmarks.reporting.figures`: the paper figures;
- :mod:`~benchmarks.reporting.document`: the report's blocks and their Markdown / HTML renderers;
- :mod:`~benchmarks.reporting.builder`: the report itself, from stored results alone;
- :mod:`~benchmarks.reporting.gymnasium`: the thesis's report and claims, the validation's summary.

The commands ``python -m benchmarks.report`` and ``python -m benchmarks.compare`` drive it.
"""
