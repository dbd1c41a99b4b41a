"""fmus.fmi3: the FMI 3.0 Model Exchange mechanics every flexarm ME FMU shares, on top of pythonfmu3 0.3.4
(design §3.3), parallel to fmus/fmi/ (the FMI 2.0 co-simulation mechanics on pythonfmu 0.7.0).

A model reads like a Reference FMU: declarations in ``__init__`` (the FlexarmSlave keyword API, so that
fmus/kinds.py declares the parameters of both twins), then ``derivatives()`` and ``outputs()`` that each call
plant/ or controllers/ (fmus/slaves_me/). This package supplies what pythonfmu3 leaves out or gets wrong:
vector variables, units, dependencies and initial unknowns (``declarations``, ``structure``), one vectorised
buffer with lazy evaluation (``model``), a complete FMU state (``state``) and the pythonfmu3 repairs
(``repairs``, docs/pythonfmu3-quirks.md M1-M17). What it shares with fmus/fmi/ (units, the state codec, the
bundle checks, the repairs both wrappers need) it imports from there: only fmus/fmi's modules that import no
FMU wrapper (``units``, ``codec``, ``bundle``, ``repairs``, ``errors``).

Inside an FMU this package is bundled under the top-level package ``fmus_me`` (``fmus_me.fmi3``, beside
``fmus_me.fmi`` with those five modules), never as ``fmus``: a process that loaded an FMI 2.0 FMU first holds
that FMU's ``fmus`` package, whose ``fmi`` has no ``fmi3`` and whose slaves import fmus.fmi at once
(docs/pythonfmu3-quirks.md M13).

May import: the standard library, numpy, pythonfmu3 and fmus/fmi's five wrapper-free modules. Never plant/,
controllers/ or the catalog (the import-linter contracts in pyproject.toml check it).
"""
from ..fmi.bundle import CONFIG_FILE
from ..fmi.errors import FmuFatalError, ParameterError
from .model import MeModel

__all__ = ["MeModel", "FmuFatalError", "ParameterError", "CONFIG_FILE"]
