"""The experiments a claim of the reproduction report names to show why its measurement differs from the source
(issue 14 item 5, issue 15 item 5): each an :class:`~harness.studies.claim_tools.Experiment`, i.e. the claim's
own evaluator re-applied to its scenarios run under other settings, so the report's "experiment" column is
measured by the same code as its "we measure" column.

* :data:`CONVERGED_ME` (t3776, §6.4.6), :data:`CONVERGED_PAPER` (Mishra): the Model Exchange run at rtol / 10
  and atol / 10 -- a result that moves is the solver's, not the loop's;
* :data:`HALF_STEP`: a sampled (co-simulation) run at half its base step, the update interval unchanged;
* :data:`SAMPLED`: the continuous loop's scenario on the sampled path instead (``interface = cs``: the
  controller held over each exchange step, its regression integrals from the plant FMU): a second, independent
  integration of the same loop;
* :data:`DELTA`: the eq 5.60 regulariser (controllers-ch5.md §7; seed L2538-L2542 assumes eta != 0):
  delta = 0 (the law exactly, singular at eta = 0), 1, and 1e5 (u3 switched off, the earlier reading);
* :data:`THRESHOLD`: the §6.6 termination threshold (0.5 per update, L4790) at 1 and 2: the 100 Hz stop is the
  instant trace R's drop per update crosses it (issue 15);
* :data:`NO_DEFLECTION_BOUND`: the flexible CTC run without the 0.5 m deflection bound (the paper gives none).

reproduce runs an experiment's runs only for the claims that differ (the runs are cached like the others).
"""
from __future__ import annotations

from .claim_tools import Experiment, Reading

__all__ = ["CONVERGED_ME", "CONVERGED_PAPER", "HALF_STEP", "HALF_STEP_100HZ", "SAMPLED", "DELTA", "THRESHOLD", "NO_DEFLECTION_BOUND",
           "variant_folder"]

CONVERGED_ME = Experiment(
    "converged", "is it the solver's tolerance? (the same Model Exchange run at rtol 1e-7, atol 1e-10)",
    (Reading("rtol 1e-7", "rtol1e-7", ("rtol=1e-07", "atol=1e-10")),))
CONVERGED_PAPER = Experiment(
    "converged", "is it the solver's tolerance? (the same Model Exchange run at rtol 1e-9, atol 1e-11)",
    (Reading("rtol 1e-9", "rtol1e-9", ("rtol=1e-09", "atol=1e-11")),))
HALF_STEP = Experiment(
    "converged", "is it the exchange step? (the same sampled run at a 0.5 ms base step, updates still every 10 ms)",
    (Reading("base step 0.5 ms", "h0.5ms", ("base_step=0.0005",)),))
HALF_STEP_100HZ = Experiment(HALF_STEP.kind, HALF_STEP.question, HALF_STEP.readings,
                             scenarios=("ch6-6link-100hz-zero", "ch6-6link-100hz-over"))
"""HALF_STEP on the 100 Hz runs of a claim that compares them with the continuous (Model Exchange) ones."""
SAMPLED = Experiment(
    "sampled path", "does an independent integration of the same loop agree? (interface = cs: the controller "
    "sampled and held at the 1 ms exchange step, its integrals from the plant FMU's own integrator)",
    (Reading("sampled at 1 ms", "cs", ("interface=cs",)),))
DELTA = Experiment(
    "readings", "does the eq 5.60 regulariser decide it? (u3 = -mu eta / (eta'eta + delta); the scenarios take "
    "delta = 1e-2, eq 5.60 is singular at eta = 0)",
    (Reading("delta = 0 (eq 5.60 exactly)", "delta0", ("controller.eta_damping=0.0",)),
     Reading("delta = 1", "delta1", ("controller.eta_damping=1.0",)),
     Reading("delta = 1e5 (u3 switched off: the earlier reading)", "delta1e5", ("controller.eta_damping=100000.0",))))
THRESHOLD = Experiment(
    "readings", "does the termination threshold decide it? (stop when trace R falls by less than the threshold "
    "over one 10 ms update: 0.5 at L4790)",
    (Reading("threshold 1.0", "thr1", ("controller.termination_threshold=1.0",)),
     Reading("threshold 2.0", "thr2", ("controller.termination_threshold=2.0",))))
NO_DEFLECTION_BOUND = Experiment(
    "readings", "is it the 0.5 m deflection bound (ours; the paper gives none)? (the CTC run without it)",
    (Reading("no deflection bound", "nobound", ("bounds.deflection=100.0",)),),
    scenarios=("twolink-flexible-ctc",))


def variant_folder(scenario: str, reading: Reading) -> str:
    """The run folder of ``scenario`` under ``reading`` (beside the scenario's own folder)."""
    return f"{scenario}~{reading.tag}"
