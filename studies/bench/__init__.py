"""Timings: ``methods`` (``axbycz bench``), ``certify``, ``plan``, ``posterior``, ``posterior_abc``,
``refine``.

Each runs as ``python -m studies.bench.NAME`` and limits BLAS to one thread before numpy is
imported, so nothing here imports numpy (the package is loaded first).
"""
