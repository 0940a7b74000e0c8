"""The running wing: a grid planned against the results folder (:mod:`~benchmarks.running.planning`:
:class:`~benchmarks.running.planning.GridOptions`, the inputs checked, the runs done and to do), its
cost (:mod:`~benchmarks.running.estimation`), studies x a profile turned into runs
(:mod:`~benchmarks.running.grid`), each trained and evaluated (:mod:`~benchmarks.running.executors`,
a local process pool or Ray) in one session under the folder's lock
(:mod:`~benchmarks.running.session`). The Gymnasium studies' runners are in
:mod:`~benchmarks.running.gymnasium`. The commands ``python -m benchmarks.replicate`` and
``python -m benchmarks.ablation`` drive it; what it produces is written through
:mod:`benchmarks.store.results`, the one results seam. It never imports the reporting wing."""
