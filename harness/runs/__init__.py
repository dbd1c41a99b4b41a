"""harness.runs: the scenario runs (``flexarm run``, ``flexarm sweep``, ``flexarm export-ssp``).

- ``scenarios`` (with ``scenario_format`` and ``overrides``): the TOML scenarios of ``runs/scenarios/``,
  validated, with ``--set`` overrides and variants;
- ``fmu_cache``: the catalog FMUs a scenario needs, built when missing or stale;
- ``assembly``: a scenario made into an engine System (instances, parameters, standard connections, step
  load), ``update_modes``: an update mode A/B/C applied to it;
- ``monitor``: the divergence monitor and the run status; ``run``: one run into a folder; ``sweep`` and
  ``workers``: many runs in parallel processes;
- ``summary`` (summary.json) and ``plots`` (the run's PNGs).

May import: harness.engine and harness.interop (the master, SSP export, third-party masters), and from
fmus only ``fmus.catalog`` (what FMUs exist and what their variables mean), ``fmus.build_all`` and
``fmus.builder`` (building them). Never plant/ or controllers/: a run talks to the physics only through
FMI, so it holds for any FMU of the catalog. The import-linter contracts in pyproject.toml check this.
"""
