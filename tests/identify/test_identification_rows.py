"""The identification rows of ``make bench`` (``benchmarks/row_identify.py``) on two seeds of short records: the
counts add up, the rows are well formed, and each verdict follows its numbers (no timing is judged here)."""

from __future__ import annotations

import copy
import json

import pytest

from benchmarks import report, row_identify

SEEDS = (0, 1)
SHORT = {
    "pendulum": {"voltages": (0.0, 2.0), "duration": 0.5},
    "bench": {"voltages": (0.0, 2.25), "samples_per_cycle": 100},
}
"""Records short enough for a test: two releases of 0.5 s, two bench cycles of 100 samples."""


@pytest.fixture(scope="module")
def measured():
    return {experiment: row_identify.fits(experiment, SEEDS, **SHORT[experiment]) for experiment in SHORT}


@pytest.fixture(scope="module")
def summaries(measured):
    return {experiment: row_identify.summarize(experiment, m) for experiment, m in measured.items()}


@pytest.fixture(scope="module")
def rows(summaries):
    return row_identify.rows(summaries["pendulum"], summaries["bench"])


def _markdown(rows):
    versions = dict.fromkeys(("sympy", "casadi", "pydy", "numpy", "scipy"), "0")
    meta = {"cpus": 2, "cpu": "test", "python": "3", "versions": versions, "bench_wall_s": 1.0}
    return report.markdown({"meta": meta, "rows": rows})


def _verdict(rows, title):
    return next(line for line in _markdown(rows).splitlines() if line.startswith(f"| {title} | "))


@pytest.mark.parametrize("experiment", sorted(SHORT))
def test_every_converged_fit_identifies_or_flags_each_candidate_and_coverage_never_exceeds_it(summaries, experiment):
    s = summaries[experiment]
    assert s["fits"] == len(SEEDS) and 0 <= s["converged"] <= s["fits"]
    assert len(s["failures"]) == s["fits"] - s["converged"]
    for name, c in s["parameters"].items():
        # a fit returns each candidate either estimated or poorly identifiable, never both, never neither
        assert c["identified"] + c["poor"] == s["converged"], name
        assert 0 <= c["covered"] <= c["identified"], name
    t = s["cpu_per_record_s"]
    assert 0 < t["min"] <= t["median"] <= t["max"] and t["min"] <= t["p90"] <= t["max"]


def test_summary_does_not_depend_on_how_the_seeds_were_dealt_to_workers(measured):
    for experiment, m in measured.items():
        dealt = {**m, "fits": m["fits"][::-1]}
        assert row_identify.summarize(experiment, dealt) == row_identify.summarize(experiment, m)


def test_rows_are_well_formed_and_render(rows):
    ids = [row["id"] for row in rows]
    assert len(set(ids)) == len(ids)
    assert {"k_pendulum_time", "k_pendulum_coverage", "k_bench_time", "k_bench_coverage"} <= set(ids)
    for row in rows:
        assert row["entries"] and row["target"] is not None and row["target_text"], row["id"]
        for e in row["entries"]:
            assert e["who"] == "ours" and e["repeats"] >= 1, (row["id"], e["name"])
            if e["median"] is None:
                assert not e["qualifies"]  # only a parameter never identified has no number
            else:
                assert e["q1"] <= e["median"] <= e["q3"], (row["id"], e["name"])
    markdown = _markdown(rows)
    assert all(row["title"] in markdown for row in rows)


def test_coverage_entries_are_the_summary_counts(rows, summaries):
    for experiment, s in summaries.items():
        row = next(r for r in rows if r["id"] == f"k_{experiment}_coverage")
        by_label = {e["label"]: e for e in row["entries"] if "label" in e}
        assert set(by_label) == set(s["parameters"])
        for name, c in s["parameters"].items():
            e = by_label[name]
            if c["identified"]:
                assert e["median"] == pytest.approx(100 * c["covered"] / c["identified"])
                assert e["qualifies"] == (c["identified"] >= row_identify.JUDGED_FRACTION * s["converged"])
            else:
                assert e["median"] is None


def test_coverage_verdict_follows_the_numbers(rows):
    row = copy.deepcopy(next(r for r in rows if r["id"] == "k_bench_coverage"))
    judged = [e for e in row["entries"] if e["qualifies"]]
    assert judged, "the short bench record identifies some parameter in both fits"
    low, high = row_identify.COVERAGE_TARGET
    inside = all(low <= e["median"] <= high for e in judged)
    assert ("| met (" in _verdict([row], row["title"])) == inside
    for e in judged:
        e["median"] = (low + high) / 2
    assert "| met (" in _verdict([row], row["title"])
    judged[0]["median"] = 100.0
    verdict = _verdict([row], row["title"])
    assert "**missed**" in verdict and f"{judged[0]['label']} 100" in verdict
    # an entry that does not qualify (identified in too few fits, or the converged count) is not judged
    judged[0]["qualifies"] = False
    assert "| met (" in _verdict([row], row["title"])


def test_time_and_loop_verdicts_follow_the_numbers(rows):
    for row in rows:
        if isinstance(row["target"], list):
            continue
        judged = [e for e in row["entries"] if e["qualifies"]]
        met = min(e["median"] for e in judged) <= row["target"]
        assert ("| met (" in _verdict([row], row["title"])) == met, row["id"]
        over = copy.deepcopy(row)
        for e in over["entries"]:
            e["median"] = 2 * row["target"]
        assert "**missed**" in _verdict([over], row["title"]), row["id"]


def test_coverage_table_states_each_parameters_counts_and_judges_as_the_row_does(summaries):
    for experiment, s in summaries.items():
        table = row_identify.coverage_table(s).splitlines()
        split = next(i for i, line in enumerate(table) if line.startswith("with the profile likelihood"))
        lines, profiled = table[:split], table[split:]
        assert f"{s['converged']} of {s['fits']} fits converged" in lines[0]
        assert f"{s['profile']['converged']} of {s['fits']} fits converged" in profiled[0]
        for part, counted in ((lines, s), (profiled, s["profile"])):
            for name, c in counted["parameters"].items():
                line = next(line for line in part if line.split()[0] == name)
                assert line.split()[1:3] == [str(c["identified"]), str(c["covered"])], line
                judged = c["identified"] > 0 and not row_identify._judged(counted, c)
                assert line.endswith("(not judged)") == judged, line
        assert sum(line.startswith("seed ") for line in lines) == s["fits"] - s["converged"]
        assert ("fitted minus true loop" in lines[-1]) == (experiment == "bench")
        assert profiled[-1].startswith("refits per fit") == (s["profile"]["converged"] > 0)


@pytest.mark.parametrize("experiment", sorted(SHORT))
def test_the_profile_counts_add_up_and_its_row_is_their_coverage(summaries, rows, experiment):
    s, p = summaries[experiment], summaries[experiment]["profile"]
    assert p["converged"] + len(p["failures"]) == s["fits"]
    for name, c in p["parameters"].items():
        assert c["identified"] + c["poor"] == p["converged"], name
        assert 0 <= c["covered"] <= c["identified"], name
    assert p["refits"]["min"] >= 2  # each fit refits at least at its first parameter's two Gauss-Newton ends
    row = next(r for r in rows if r["id"] == f"k_{experiment}_coverage_profile")
    assert "identification" not in row  # the summary rides along once, on the Gauss-Newton row
    by_label = {e["label"]: e for e in row["entries"] if "label" in e}
    for name, c in p["parameters"].items():
        if c["identified"]:
            assert by_label[name]["median"] == pytest.approx(100 * c["covered"] / c["identified"])
        else:
            assert by_label[name]["median"] is None


def test_the_table_is_read_back_from_the_rows_results_json_holds(rows, summaries, tmp_path, monkeypatch, capsys):
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "results.json").write_text(json.dumps({"meta": {}, "rows": rows}))
    monkeypatch.setattr(row_identify, "ROOT", tmp_path)
    assert row_identify.main(["--from-results"]) == 0
    expected = "\n".join(row_identify.coverage_table(summaries[e]) for e in ("pendulum", "bench"))
    assert capsys.readouterr().out == expected


def test_the_bench_reruns_the_step_by_name():
    from benchmarks import run

    assert run._arguments(["--only", "identification"]).only == ["identification"]
