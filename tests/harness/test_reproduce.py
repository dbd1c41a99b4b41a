"""flexarm reproduce: the claims registry covers every claim of the four reference notes, the design claims
agree, and the quick form runs end to end and writes a report whose every claim row is measured or explained."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from harness.studies import claims

# shared/ sits beside the project root (on developer machines and in CI alike)
REF = Path(__file__).resolve().parents[2].parent / "shared" / "docs" / "reference"


def _section(text: str, start: str, stop: str = "\n## ") -> str:
    i = text.index(start)
    j = text.find(stop, i + len(start))
    return text[i: j if j > 0 else None]


def _note_ids() -> set[str]:
    ids: set[str] = set()
    m = (REF / "models-ch2-4.md").read_text()
    ids |= {f"M-{x}" for x in re.findall(r"^\| (C\d+) \|", _section(m, "## 4. Checkable claims"), re.M)}
    c = (REF / "controllers-ch5.md").read_text()
    ids |= {f"C5-{x}" for x in re.findall(r"^- ([CS]\d+) \(", _section(c, "## 13. Checkable claims"), re.M)}
    a = (REF / "adaptive-ch6.md").read_text()
    ids |= {f"A6-{x}" for x in re.findall(r"^(\d+)\. ", _section(a, "## 8. Checkable claims"), re.M)}
    d = (REF / "ced-modal-2link.md").read_text()
    for fig in re.findall(r"^- (Fig\. \d+|Section V)", _section(d, "## 6."), re.M):
        ids.add("CED-" + fig.replace("Fig. ", "Fig").replace("Section ", "Sec"))
    if "Table 3" in _section(d, "## 4."):
        ids.add("CED-Table3")
    if "Table 4" in _section(d, "## 6."):
        ids.add("CED-Table4")
    return ids


@pytest.mark.skipif(not REF.exists(), reason="reference notes not available")
def test_registry_covers_every_claim_of_the_notes():
    ids = _note_ids()
    assert len(ids) >= 30 + 27 + 19 + 6
    have = set(claims.claims_by_id())
    assert not ids - have, f"claims without an evaluator: {sorted(ids - have)}"
    assert len(have) == len(claims.CLAIMS), "duplicate claim ids"


def test_every_claim_has_a_source_reference_and_statement():
    for c in claims.CLAIMS:
        assert c.lines and c.statement and c.source_value, c.id


def test_design_claims_agree():
    ctx = claims.Context(runs=claims.Runs(None), tests=None, quick=True)
    must = ["M-C1", "M-C24", "M-C25", "C5-C1", "C5-C2", "C5-C3", "C5-C4", "C5-C5", "C5-C6", "A6-4", "CED-Table3",
            "CED-Table4"]
    by = claims.claims_by_id()
    for cid in must:
        v = by[cid].evaluate(ctx)
        assert v.verdict == "agrees", (cid, v)
        assert v.measured and v.measured != "—"


def test_table3_within_half_a_percent():
    from harness.reference.tables import ced_tables

    t = ced_tables()
    for th in (0.0, 0.1):
        assert t[("table3", th)]["rel_Kv"] < 0.005
        assert t[("table3", th)]["rel_Kp"] < 0.005


def test_simulation_claims_without_runs_say_why():
    ctx = claims.Context(runs=claims.Runs(None), tests=None, quick=True)
    for c in claims.CLAIMS:
        if c.kind == "sim":
            v = c.evaluate(ctx)
            assert v.verdict == "cannot be evaluated" and v.why, c.id


def test_quick_reproduce_writes_report(tmp_path):
    from harness.studies.reproduce import reproduce

    report = reproduce(tmp_path, quick=True, jobs=2, progress=None)
    text = report.read_text()
    assert "Update-rate study" in text and "report/update_rate_summary.png" in text
    assert (tmp_path / "report" / "update_rate_summary.png").exists()
    rows = [r for r in text.splitlines() if re.match(r"^\| (M-C|C5-|A6-|CED-)", r)]
    ids = {r.split("|")[1].strip() for r in rows}
    assert ids == set(claims.claims_by_id())
    for r in rows:
        cells = [x.strip() for x in re.split(r"(?<!\\)\|", r.strip().strip("|"))]
        run, measured, verdict, why = cells[4], cells[5], cells[6], cells[7]
        assert run, r
        assert verdict in ("agrees", "**differs**", "cannot be evaluated"), r
        assert (measured and measured != "—") or why, r
        if verdict == "cannot be evaluated":
            assert why, r
    # the quick runs themselves produced measured rows (one scenario per simulated section)
    assert "ch6-6link-100hz-zero" in text and "twolink-rigid-ced" in text and "t3776-case2" in text
    pngs = list((tmp_path / "report").glob("*.png"))
    assert len(pngs) >= 4


def test_study_command_writes_key_numbers_limits_and_figure(tmp_path):
    """`flexarm study --quick` (shortened to 3.5 s runs): the 100 Hz key numbers are measured (estimation stops
    inside 3.5 s: at 2.7 s since the estimator takes its integrals from the plant), every mode and both
    controllers are swept, and the limits are printed."""
    import subprocess
    import sys

    # a fresh process, as `flexarm study` is: this one may hold FMU modules of other build folders
    code = "from harness.studies.update_study import study; study(%r, quick=True, jobs=2, duration=3.5)" % str(tmp_path)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900,
                          cwd=Path(__file__).resolve().parents[2])
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = proc.stdout
    text = (tmp_path / "STUDY.md").read_text()
    row = next(r for r in text.splitlines() if r.startswith("| 100 Hz zero-initial: estimation stop time"))
    measured = float(row.split("|")[3])
    assert 0.0 < measured < 3.5  # measured by the run, not copied (the report's 1.07 s is in the source column)
    assert "largest stable interval (ms): Adaptive A:" in out and "CTC B:" in out
    sweep = [r for r in text.splitlines() if re.match(r"^\| (Adaptive|CTC) \| [ABC] \| (1|10|100) \| [a-z ]+ \|", r)]
    assert len(sweep) == 18
    assert (tmp_path / "update_rate_summary.png").stat().st_size > 10_000


# ------------------------------------------------------------------------ runs and experiments of the claims
def test_every_simulation_claim_names_its_run_and_an_experiment():
    """A simulation claim names the scenarios it is judged on and the path: the seeds' continuous loops on the
    Model Exchange path (as the shipped scenarios run them), the 100 Hz study on the sampled path; and the
    experiments its row shows when it differs, each with readings that change something."""
    from harness.runs.scenarios import load_scenario

    for c in claims.CLAIMS:
        if c.kind != "sim":
            continue
        if not c.scenarios:  # only a claim that says why it cannot be evaluated runs nothing
            v = c.evaluate(claims.Context(runs=claims.Runs(None)))
            assert v.verdict == "cannot be evaluated" and v.why, c.id
            continue
        assert c.judged_on in ("me", "cs"), c.id
        if c.judged_on == "me":
            assert not any("100hz" in n for n in c.scenarios), c.id
        else:
            assert any("100hz" in n for n in c.scenarios), c.id
        for n in c.scenarios:
            if c.judged_on == "me" or "100hz" in n:
                assert load_scenario(n).interface == c.judged_on, (c.id, n)
        assert c.experiments, f"{c.id}: no experiment to show why it differs"
        for exp in c.experiments:
            assert exp.kind in ("converged", "sampled path", "readings"), (c.id, exp.kind)
            assert exp.question and exp.readings, c.id
            assert set(exp.varied(c.scenarios)) <= set(c.scenarios), c.id
            for r in exp.readings:
                assert r.sets and r.tag and r.label, (c.id, r)
                for n in exp.varied(c.scenarios):
                    load_scenario(n).with_sets(list(r.sets))  # every override is valid for the scenario


def _fake_run(folder, interface="me", t_end=1.0, **extra):
    import json

    folder.mkdir(parents=True)
    s = {"scenario": folder.name, "status": extra.pop("status", "ok"), "t_end": t_end, "interface": interface, "solver": "BDF",
         "rtol": 1e-6, "base_step": 1e-3, "update_mode": "B", "update_interval": 1e-3, "sets": [], **extra}
    (folder / "summary.json").write_text(json.dumps(s))


def test_rows_show_the_run_and_the_experiment_of_a_differing_claim(tmp_path):
    """The renderer puts the claim's run (scenario, path, solver and rtol, read from its summary.json) in the
    row, and for a claim that differs the experiment's question and its result under every reading, measured
    by the claim's own evaluator on the variant runs (here: a fake claim on fake runs)."""
    from harness.studies.claim_experiments import variant_folder
    from harness.studies.claim_report import claims_table, evaluate_experiments, experiment_tasks
    from harness.studies.claim_tools import Claim, Experiment, Reading, Verdict, safe

    _fake_run(tmp_path / "demo", t_end=2.0)
    exp = Experiment("readings", "does the length decide it?", (Reading("short", "short", ("duration=1.0",)),
                                                                 Reading("long", "long", ("duration=9.0",))))

    def evaluate(ctx):
        t = ctx.runs.summary("demo")["t_end"]
        return Verdict(f"t_end = {t:g} s", "agrees" if t > 5 else "differs", "too short")

    c = Claim("X-1", "note", "L1", "runs long", "long", safe(evaluate), "sim", ("demo",), "x", "me", (exp,))
    runs = claims.Runs(tmp_path)
    results = [(c, c.evaluate(claims.Context(runs=runs)))]
    assert results[0][1].verdict == "differs"
    tasks = experiment_tasks(results, tmp_path)
    assert [(t[0], t[1], Path(t[2]).name) for t in tasks] == [("demo", ["duration=1.0"], "demo~short"),
                                                              ("demo", ["duration=9.0"], "demo~long")]
    _fake_run(tmp_path / variant_folder("demo", exp.readings[0]), t_end=1.0)
    _fake_run(tmp_path / variant_folder("demo", exp.readings[1]), t_end=9.0)
    done = evaluate_experiments(results, claims.Runs(tmp_path))
    row = claims_table(results, runs, done)[-1]
    cells = [x.strip() for x in re.split(r"(?<!\\)\|", row.strip().strip("|"))]
    assert cells[4] == "demo (ME, BDF rtol 1e-06)"
    assert cells[6] == "**differs**"
    assert cells[8].startswith("readings: does the length decide it?")
    assert "short: differs (t_end = 1 s)" in cells[8] and "long: agrees (t_end = 9 s)" in cells[8]
    # an agreeing claim shows no experiment; a sampled run shows its step and update interval
    _fake_run(tmp_path / "demo-cs", interface="cs", update_mode="A", update_interval=0.01)
    c2 = Claim("X-2", "note", "L1", "s", "v", safe(lambda ctx: Verdict("m", "agrees")), "sim", ("demo-cs",), "x",
               "cs", (exp,))
    row = claims_table([(c2, c2.evaluate(claims.Context(runs=runs)))], runs, {})[-1]
    cells = [x.strip() for x in re.split(r"(?<!\\)\|", row.strip().strip("|"))]
    assert cells[4] == "demo-cs (CS, step 1 ms, mode A every 10 ms)" and cells[8] == "—"


def test_design_and_test_claims_say_they_use_no_run():
    from harness.studies.claim_report import run_cell

    by = claims.claims_by_id()
    assert run_cell(by["C5-C1"], claims.Runs(None)).startswith("no run: computed")
    assert run_cell(by["M-C2"], claims.Runs(None)).startswith("no run: the unit test")
    assert "not run in this form" in run_cell(by["C5-S2"], claims.Runs(None))
    assert "ME, BDF rtol 1e-06" in run_cell(by["C5-S2"], claims.Runs(None))


def test_reproduce_cli_refuses_unknown_cap_and_skip_names(tmp_path):
    import subprocess
    import sys

    for extra in (["--cap", "no-such-scenario=1"], ["--cap", "twolink-flexible=x"], ["--skip", "nope"]):
        proc = subprocess.run([sys.executable, "-m", "harness.cli", "reproduce", "--out", str(tmp_path), *extra],
                              capture_output=True, text=True, timeout=120, cwd=Path(__file__).resolve().parents[2])
        assert proc.returncode == 2, (extra, proc.stderr)
        assert proc.stderr.count("\n") == 1 and ("--cap" in proc.stderr or "--skip" in proc.stderr), proc.stderr


def test_an_interrupted_run_is_not_judged(tmp_path):
    """A run stopped by a signal (status interrupted, e.g. a killed reproduce) leaves its summary.json; a claim on
    it cannot be evaluated rather than "differs"."""
    _fake_run(tmp_path / "t3776-case1", status="interrupted")
    v = claims.claims_by_id()["C5-S2"].evaluate(claims.Context(runs=claims.Runs(tmp_path)))
    assert v.verdict == "cannot be evaluated" and "interrupted" in v.why
