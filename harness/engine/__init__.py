"""harness.engine: the FMI co-simulation engine, shaped like libcosim and usable with any FMI 2.0 CS FMU.

Rooms (each imports only the ones listed before it):

- ``errors``: ConfigError (before anything runs), SimulationError (an FMU failed), Interrupted, did_you_mean;
- ``fmu``: an FMU's model description (FmuInfo) and its extraction; ``pool``: instances kept across runs;
- ``system``: a System of FMU instances and connections, its validation and its stepping orders;
  ``update_modes``: the controller update modes A, B, C (the vocabulary; harness/runs applies them);
- ``timeseries``: the one TimeSeries class and its one CSV dialect (results.csv);
- ``slave``: one FMU instance as the master drives it; ``algorithms``: Jacobi and Gauss-Seidel;
- ``observers`` (Recorder, ProgressBar), ``manipulators`` (Overrides, TransferHook, SetAt), ``faults``;
- ``execution``: the Execution life cycle and ``simulate``;
- ``me_unit`` (one FMI 3.0 Model Exchange instance), ``me``: the Model Exchange master, ME FMUs coupled into
  one ODE for scipy's solvers (``simulate_me``; a System of ``interface = "me"``).

May import: the standard library, numpy and FMPy. Nothing else of the package: not plant/ or controllers/
(the engine knows no physics: a model is whatever an FMU computes) and not fmus/ (it runs any FMU, ours or
not, through FMI alone), nor any other room of harness/ (they all build on it). The import-linter
contracts in pyproject.toml check this.
"""
from .errors import ConfigError, Interrupted, SimulationError, did_you_mean
from .execution import Execution, RunResult, StopRequest, simulate, stop_on_sigint
from .fmu import FmuInfo, VariableInfo, fmu_info
from .manipulators import Manipulator, Overrides, SetAt, TransferHook
from .me import Divergence, Limit, MeExecution, simulate_me
from .observers import Observer, ProgressBar, Recorder
from .system import ALGORITHMS, Connection, Instance, System, split_name, steps_of
from .timeseries import TimeSeries
from .update_modes import UPDATE_MODES, UpdateMode

__all__ = [
    "ConfigError", "Interrupted", "SimulationError", "did_you_mean", "Execution", "RunResult", "StopRequest",
    "simulate", "stop_on_sigint", "FmuInfo", "VariableInfo", "fmu_info", "Manipulator", "Overrides", "SetAt",
    "TransferHook", "Observer", "ProgressBar", "Recorder", "ALGORITHMS", "Connection", "Instance", "System",
    "split_name", "steps_of", "TimeSeries", "UPDATE_MODES", "UpdateMode", "Divergence", "Limit", "MeExecution",
    "simulate_me",
]
