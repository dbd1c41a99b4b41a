"""harness.interop: flexarm systems in other tools' hands. ``ssp``: export and load SSP 1.0 (any SSP tool
reads what the engine runs); ``thirdparty``: the same system run by libcosim or Ecos, returning the
engine's RunResult; ``container``: a whole system as one container FMU (fmu-manipulation-toolbox).

May import: harness.engine (the System, RunResult and TimeSeries the tools are given and give back), the
standard library, numpy, FMPy and the third-party tools themselves (imported on use: they are the optional
extra ``interop``). Nothing of fmus/, plant/ or controllers/: an exported system is FMUs and connections,
whoever built the FMUs. The import-linter contracts in pyproject.toml check this.
"""
