"""What a command does, end to end: the floor between the commands and the two wings.

A command parses its flags into a frozen options object and calls one job here; a job runs the
running wing (train, resumably) and then the reporting wing (tables, report), which never import
each other. :mod:`benchmarks.jobs.grid` is the viewpoint-planning grid (``replicate`` and
``ablation``), :mod:`benchmarks.jobs.gymnasium` the thesis and validation studies.
"""
