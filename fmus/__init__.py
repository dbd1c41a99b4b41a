"""fmus: the flexarm FMUs. Thin pythonfmu slaves around plant/ and controllers/ (``fmus/slaves/``, one
script per kind, in the Reference-FMU shape: declarations, then a ``do_step`` that calls one plant/ or
controllers/ function), the FMI mechanics they share (``fmus/fmi/``), what they share at run time
(``fmus/runtime.py``), their FMI 3.0 Model Exchange twins (``fmus/slaves_me/`` on the mechanics of
``fmus/fmi3/`` and ``fmus/runtime_me.py``; each kind's parameters declared once for both in ``fmus/kinds.py``,
the glue both share in ``fmus/glue.py``), the catalog of (robot, kind) FMUs (``fmus/catalog.py``) and the
builders (``fmus/builder.py``, ``fmus/builder_me.py``, ``fmus/build_all.py``).

May import: plant/ and controllers/ (the physics a slave wraps; every FMU bundles both), pythonfmu, numpy,
scipy. Never harness/ (the FMUs must run in any FMI host). ``fmus.fmi`` imports neither plant/ nor
controllers/. harness/ may use ``fmus.catalog``, ``fmus.build_all`` and ``fmus.builder`` only (what FMUs exist,
how to build them, what their variables mean), never a slave or the FMI mechanics. The import-linter
contracts in pyproject.toml check all of this.

This file stays import-free: every FMU carries it as the ``fmus`` package of its resources/.
"""
