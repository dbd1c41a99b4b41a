"""flexarm's harness: everything a user touches, as six rooms that import only downward (design §2)::

    cli  >  studies  >  runs | reference  >  interop  >  engine

- ``engine``: the FMI co-simulation engine (libcosim-shaped, any FMU): systems, Jacobi and Gauss-Seidel,
  observers, manipulators, the execution, instance pool, time series;
- ``interop``: SSP 1.0, libcosim and Ecos, container FMUs;
- ``runs``: scenarios, FMU cache, system assembly, update modes, runs, sweeps, summaries and plots;
- ``reference``: the only code here that imports plant/ and controllers/: the monolithic reference, the
  design tables, the kernel timings;
- ``studies``: claims, the reproduction report, the update-rate study, the benchmarks;
- ``cli``: the ``flexarm`` command.

``runs`` and ``reference`` are siblings and never import each other. From fmus/, harness uses only the
catalog and the builder. The import-linter contracts in pyproject.toml state all of this, and
tests/test_contracts.py checks them.
"""
