"""Benchmarks: one module per benchmark (``chekhov bench NAME`` runs ``chekhov_app.bench.NAME.main``), shared
timing, memory and report helpers in ``_common``; results go under ``docs/benchmarks/``."""
