"""The plant's dynamics kernel (issue 19): a parameter with a deterministic default (lagrange, numpy only: the
same result on every host), and an output ``backend_used`` saying which kernel ran ("auto" resolved), on
both twins, read by FMPy alone; a scenario run names it in summary.json."""
from __future__ import annotations

import pytest

fmpy = pytest.importorskip("fmpy")

from fmus.catalog import BACKENDS, entry  # noqa: E402
from harness.engine.fmu import fmu_info  # noqa: E402
from plant.dynamics import available_backends  # noqa: E402

AUTO = "pinocchio" if "pinocchio" in available_backends() else "lagrange"  # a lumped arm's "auto"


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_default_backend_is_lagrange_and_the_one_that_ran_is_an_output(catalog_fmus, interface):
    path = str(catalog_fmus[entry("twolink-rigid", "Plant", interface).file_name])
    v = fmu_info(path).variables
    assert BACKENDS[int(float(v["backend"].start))] == "lagrange"
    assert v["backend_used"].causality == "output"
    kw = dict(fmi_type="ModelExchange" if interface == "me" else "CoSimulation", stop_time=0.01,
              output=["backend_used"])
    for asked, ran in ((None, "lagrange"), ("auto", AUTO), ("rnea", "rnea"), ("lagrange", "lagrange")):
        start = {} if asked is None else {"backend": BACKENDS.index(asked)}
        r = fmpy.simulate_fmu(path, start_values=start, **kw)
        assert {BACKENDS[int(x)] for x in r["backend_used"]} == {ran}, asked


def test_summary_names_the_kernel(tmp_path, catalog_fmus):
    import json

    from harness.cli import main

    build = next(iter(catalog_fmus.values())).parent

    for sets, ran in (([], AUTO), (["plant.backend=1"], "lagrange")):
        out = tmp_path / str(len(sets))
        args = ["run", "twolink-rigid-ctc", "--quiet", "--out", str(out), "--build-dir", str(build),
                "--set", "interface=cs", "--set", "duration=0.01"]
        for s in sets:
            args += ["--set", s]
        assert main(args) == 0
        assert json.loads((out / "summary.json").read_text())["plant_backend"] == ran
