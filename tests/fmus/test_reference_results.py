"""The regression oracle of every catalog FMU, as in the Reference FMUs: a reference result at the FMU's
default experiment, committed beside the slaves (``fmus/slaves/reference/<Model>_ref.csv``; the Model
Exchange twins' in ``fmus/slaves_me/reference/``; the results.csv dialect of harness.engine.TimeSeries),
against a fresh standalone FMPy simulation of the FMU built from the current sources (``fmpy.simulate_fmu``
with the default experiment, every output recorded; CVode for the Model Exchange FMUs).

The tolerance (1e-7 relative, 1e-9 of the column's largest magnitude absolute) is far above round-off
(the runs are deterministic; the dynamics kernels agree to ~1e-12) and far below any change of a model,
a default parameter or a declaration, each of which moves some output by much more.

``python -m tests.fmus.test_reference_results [BUILD_DIR]`` rebuilds the catalog FMUs into BUILD_DIR (or
uses the ones there) and rewrites the reference files: do it only for a change that is meant to change a
result, and say why in the commit.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from fmus.catalog import entries  # noqa: E402
from harness.engine.fmu import fmu_info  # noqa: E402
from harness.engine.timeseries import TimeSeries  # noqa: E402

REFERENCE_DIRS = {i: Path(__file__).resolve().parents[2] / "fmus" / d / "reference"
                  for i, d in (("cs", "slaves"), ("me", "slaves_me"))}
ENTRIES = entries(interface="all")
IDS = [e.model_name for e in ENTRIES]
RTOL, ATOL_SCALE = 1e-7, 1e-9


def reference_file(e) -> Path:
    return REFERENCE_DIRS[e.interface] / f"{e.model_name}_ref.csv"


def standalone(fmu: Path) -> TimeSeries:
    """The FMU alone at its default experiment (FMPy's own loop), every output, as a TimeSeries."""
    info = fmu_info(fmu)
    result = fmpy.simulate_fmu(str(fmu))
    names = [n for n in result.dtype.names if n != "time"]
    data = np.column_stack([result[n] for n in names]) if names else np.zeros((len(result), 0))
    return TimeSeries(result["time"], names, data, [info.variables[n].unit for n in names])


def test_every_catalog_fmu_has_a_reference_result():
    missing = [e.model_name for e in ENTRIES if not reference_file(e).is_file()]
    assert not missing, missing
    extra = {p for d in REFERENCE_DIRS.values() for p in d.glob("*_ref.csv")} - {reference_file(e) for e in ENTRIES}
    assert not extra, extra


@pytest.mark.parametrize("e", ENTRIES, ids=IDS)
def test_standalone_simulation_matches_the_reference_result(catalog_fmus, e):
    ref = TimeSeries.from_csv(reference_file(e))
    new = standalone(catalog_fmus[e.file_name])
    assert new.names == ref.names and new.units == ref.units
    np.testing.assert_array_equal(new.times, ref.times)
    assert len(ref) > 1 and np.all(np.isfinite(ref.data))
    for j, name in enumerate(ref.names):
        scale = max(1.0, float(np.max(np.abs(ref.data[:, j]))))
        np.testing.assert_allclose(new.data[:, j], ref.data[:, j], rtol=RTOL, atol=ATOL_SCALE * scale,
                                   err_msg=f"{e.model_name}: {name}")


def main(argv=None) -> int:  # pragma: no cover - writes the reference results
    from fmus.build_all import build

    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path("fmus") / "build"
    paths = {p.name: p for p in build("all", out)}
    for e in ENTRIES:
        reference_file(e).parent.mkdir(parents=True, exist_ok=True)
        standalone(paths[e.file_name]).to_csv(reference_file(e))
        print(f"wrote {reference_file(e)}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
