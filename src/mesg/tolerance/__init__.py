"""Tolerance analysis and yield of one fixed design over a population of rotors.

* :mod:`~mesg.tolerance.spec` — the TOML spec: distributions, correlations, the design,
  the requirements;
* :mod:`~mesg.tolerance.sampling` — deterministic per-block random streams and the true
  plants they give;
* :mod:`~mesg.tolerance.evaluate` — the fixed design against a batch of plants: exact
  FRFs in one compiled call, stability from batched eigenvalues;
* :mod:`~mesg.tolerance.metrics` — the columns of one row per sample;
* :mod:`~mesg.tolerance.executors` — in-process, local processes, dask.distributed;
* :mod:`~mesg.tolerance.run` — the run streamed to Parquet, resumable;
* :mod:`~mesg.tolerance.analysis` — yield with its interval, sensitivity ranking,
  worst samples;
* :mod:`~mesg.tolerance.sensitivity` — first-order closed-form sensitivities of the
  coupling to each parameter's error;
* :mod:`~mesg.tolerance.report` — figures, tables, worst cases as parameter files.
"""
