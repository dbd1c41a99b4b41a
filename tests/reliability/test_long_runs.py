"""Issue 9 part 5 (short form): instantiate/step/terminate/free cycles of FMUs in one process without a crash,
a hang or memory growth above the bound. Default run: 200 cycles of the plant and the adaptive controller;
``-m slow``: 1000 cycles of every kind of the 2-link and 6-link robots. The 10-minute soak is
benchmarks/soak.py (not run in CI). Figures measured: docs/reliability.md."""
from __future__ import annotations

import pytest

pytest.importorskip("fmpy")

from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import cycle_fmu  # noqa: E402

WARMUP = 50  # cycles: the first load imports numpy/scipy/plant into the process (~110 MiB, once)
BOUND_KIB_PER_CYCLE = 64  # measured 15-30 KiB per cycle (docs/reliability.md)


def check(samples, cycles):
    growth = samples[-1] - samples[1]  # after the warm-up sample
    per_cycle = growth / (cycles - WARMUP)
    assert per_cycle <= BOUND_KIB_PER_CYCLE, (samples, per_cycle)
    return per_cycle


@pytest.mark.parametrize("fmu", ["TwoLinkRigidPlant", "Ch66LinkAdaptive"])
def test_200_cycles(scenario_fmus, fmu):
    check(cycle_fmu(scenario_fmus / f"{fmu}.fmu", 200, sample_every=WARMUP), 200)


@pytest.mark.slow
@pytest.mark.parametrize("fmu", ["TwoLinkRigidPlant", "TwoLinkRigidMotors", "TwoLinkRigidTrajectory", "TwoLinkRigidCTC",
                                 "TwoLinkRigidCED", "Ch66LinkPlant", "Ch66LinkMotors", "Ch66LinkTrajectory",
                                 "Ch66LinkAdaptive", "Ch66LinkNonAdaptive"])
def test_1000_cycles_of_every_kind(scenario_fmus, fmu):
    check(cycle_fmu(scenario_fmus / f"{fmu}.fmu", 1000, sample_every=WARMUP), 1000)
