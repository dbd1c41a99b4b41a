"""harness.studies: what the runs are for. ``reproduce`` (every seed case, the claims table, REPORT.md),
``update_study`` (the controller update-rate study, STUDY.md), ``continuous_study`` (the seeds' continuous
runs under the continuous reference with their convergence evidence, docs/continuous-reference.md), ``claims`` with ``claim_tools`` and
``claim_evaluators`` (every checkable claim of the reference notes, each measured), ``report_md`` (the
Markdown both reports share), ``bench`` and ``bench_master`` (``flexarm bench``: speed as ratios measured in
one run).

May import: harness.runs (to run scenarios), harness.reference (the oracle, the design tables, the kernel
timings), harness.interop and harness.engine, and ``fmus.catalog``. Not plant/ or controllers/ directly (the
reference room holds that code) and not harness.cli. The import-linter contracts in pyproject.toml check
this.
"""
