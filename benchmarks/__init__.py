"""The harness (docs/design.md section 5, with a picture of its floors).

The top level holds only the commands, each a thin door that parses its flags into a frozen
options object and calls the floors below:

- ``python -m benchmarks.replicate`` (every study of the three papers, then the Gymnasium studies
  and the report) and ``python -m benchmarks.ablation NAME`` (one study);
- ``python -m benchmarks.report`` (the report from stored runs alone) and
  ``python -m benchmarks.compare`` (does a change move an accuracy or a verdict?);
- ``python -m benchmarks.thesis`` and ``python -m benchmarks.validation`` (the Gymnasium studies).

The floors, one package each (import-linter's layers contract, ``tox -e lint``):

- :mod:`benchmarks.running` and :mod:`benchmarks.reporting`, the two wings, which never import
  each other;
- :mod:`benchmarks.store`, the results seam, which both wings import and which imports neither;
- :mod:`benchmarks.definitions`: the catalog, studies, profiles and settings.

Each floor the Gymnasium family touches has a room of its own, ``gymnasium/``.
"""
