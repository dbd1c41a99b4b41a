"""fmus.fmi: the FMI 2.0 mechanics every flexarm FMU shares, on top of pythonfmu 0.7.0 (design §3.3, §4).

A concrete slave reads like a Reference FMU: declarations in ``__init__``, then hooks that each call one
plant/ or controllers/ function (fmus/slaves/). This package supplies what pythonfmu leaves out: vector
variables, units, dependencies and InitialUnknowns (``variables``, ``xml``), a guarded ``do_step`` on one
buffer (``slave``, ``hotpath``), a full save/restore (``state``), the manifest and bundle checks
(``bundle``) and the pythonfmu 0.7.0 repairs (``repairs``, docs/pythonfmu-quirks.md).

May import: the standard library, numpy and pythonfmu. Never plant/ or controllers/: these are the FMI
mechanics, the same for any model (the demo oscillator FMU uses them with no physics of ours), and every
FMU carries this package in its resources/ (the import-linter contracts in pyproject.toml check it).
"""
from .bundle import CONFIG_FILE, package_manifest, use_bundled_packages
from .slave import FlexarmSlave
from .state import decode_state, encode_state
from .errors import FmuFatalError, ParameterError
from .variables import DISPLAY_UNITS, UNITS

__all__ = ["FlexarmSlave", "ParameterError", "FmuFatalError", "UNITS", "DISPLAY_UNITS", "CONFIG_FILE",
           "encode_state", "decode_state", "package_manifest", "use_bundled_packages"]
