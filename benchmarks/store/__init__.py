"""The results seam (:mod:`~benchmarks.store.results`): the one module that writes and reads stored
runs. Both wings import it (the running wing writes through it, the reporting wing reads through
it); it imports neither, only the definitions and the core."""
