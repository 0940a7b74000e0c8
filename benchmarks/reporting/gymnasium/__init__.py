"""The Gymnasium studies' reports: the thesis study's claims
(:mod:`~benchmarks.reporting.gymnasium.thesis_claims`) and report
(:mod:`~benchmarks.reporting.gymnasium.thesis_report`), and the validation's summary and verdicts
(:mod:`~benchmarks.reporting.gymnasium.validation_summary`). They read the runs' JSON files and import
nothing that trains."""
