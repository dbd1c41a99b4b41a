"""The speed work changes no result (issue 17): a short ch6-6link-100hz-zero co-simulation (0.3 s, the adaptive
controller estimating, 100 Hz parameter hold, flexible plant, the motors as their own FMU) through the catalog
FMUs and our master, recorded as ``flexarm run`` records it (every output at the 10 ms record interval, the
divergence monitor on), against the same run of the code before the issue 17 FMU and plant changes (commit
5a4f52c, written by ``python tests/harness/test_unchanged_results.py --write FILE`` on that tree).

The existing checks would not see a small change (co-simulation against the monolithic reference to 1e-3 rad,
the FMUs' reference results to 1e-7 relative); this one holds the angles and deflections to 1e-12 and every
output to 1e-10 of its column's magnitude. The figures depend on the floating-point libraries: on the numpy and
Pinocchio versions the file was written with they agree bitwise (measured), elsewhere the bounds are 1e-7
(still far below any change of a model, far above a different BLAS's rounding).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

GOLDEN = Path(__file__).parent / "golden" / "ch6-6link-100hz-zero_0.3s.csv"
SCENARIO, SETS = "ch6-6link-100hz-zero", ["duration=0.3", "controller.regression_quadrature=1"]
"""(regression_quadrature = 1: the estimator's held-sample rule, as before issue 15 gave it the plant's integrals)"""


def _versions() -> dict:
    try:
        import pinocchio

        pin = pinocchio.__version__
    except ImportError:
        pin = None
    return {"numpy": np.__version__, "pinocchio": pin, "python": sys.version.split()[0]}


def run(build_dir=None):
    """(names, rows) of the short run, recorded as flexarm run records it."""
    from harness.engine import simulate
    from harness.runs.assembly import build_system
    from harness.runs.monitor import DivergenceMonitor
    from harness.runs.scenarios import load_scenario

    p = build_system(load_scenario(SCENARIO, SETS), build_dir)
    sc = p.scenario
    r = simulate(p.system, sc.duration, record=p.record, record_interval=sc.record_interval,
                 observers=[DivergenceMonitor(p)], manipulators=p.manipulators)
    r.raise_for_status()
    keep = [j for j, n in enumerate(r.series.names) if n != "plant.backend_used"]  # a column added since (issue 19)
    return [r.series.names[j] for j in keep], np.column_stack([r.series.times, r.series.data[:, keep]])


def write(path: Path) -> None:
    names, rows = run()
    lines = ["# " + json.dumps(_versions()), ",".join(["time"] + names)]
    lines += [",".join(repr(float(x)) for x in row) for row in rows]
    tmp = Path(str(path) + ".tmp")
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(path)


def read(path: Path):
    text = path.read_text().splitlines()
    meta = json.loads(text[0][2:])
    names = text[1].split(",")[1:]
    rows = np.array([[float(x) for x in line.split(",")] for line in text[2:]])
    return meta, names, rows


def test_short_ch6_cosimulation_equals_the_code_before_the_speed_work(scenario_fmus):
    pytest.importorskip("fmpy")
    meta, names, before = read(GOLDEN)
    now_names, now = run(scenario_fmus)
    assert now_names == names and now.shape == before.shape
    same_libs = {k: meta.get(k) for k in ("numpy", "pinocchio")} == {k: _versions()[k] for k in ("numpy", "pinocchio")}
    angle_tol, rel_tol = (1e-12, 1e-10) if same_libs else (1e-7, 1e-7)
    np.testing.assert_array_equal(now[:, 0], before[:, 0])
    for j, name in enumerate(names, start=1):
        diff = float(np.max(np.abs(now[:, j] - before[:, j])))
        if name.startswith(("plant.theta[", "plant.beta[")):
            assert diff <= angle_tol, (name, diff)
        scale = max(1.0, float(np.max(np.abs(before[:, j]))))
        assert diff <= rel_tol * scale, (name, diff, scale)


from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)

if __name__ == "__main__":  # python tests/harness/test_unchanged_results.py --write FILE
    if len(sys.argv) != 3 or sys.argv[1] != "--write":
        raise SystemExit("usage: python tests/harness/test_unchanged_results.py --write FILE")
    write(Path(sys.argv[2]))
