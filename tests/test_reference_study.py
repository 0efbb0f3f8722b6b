"""The reference study's logic (verify/studies/reference.py) on synthetic ensembles with
known answers: no simulation runs. The criterion (docs/model.md §10.5), the stiffness
search, the stiffest reference carried to every field, and the cheapest accurate setting."""

from __future__ import annotations

import math

import pytest

from verify.studies import reference as ref

N = len(ref.FIGURE_NAMES)


def fake(mean_d: float, se: float = 0.001, cpu: float = 1.0) -> dict:
    mean = [1.0] * N
    mean[ref.FIGURE_NAMES.index("all:mean_d")] = mean_d
    return {"mean": mean, "se": [se] * N, "cpu_seconds_per_run": cpu, "completed": 8, "reused": False}


def test_compare_allows_two_combined_standard_errors_or_the_relative_bound():
    a, b = fake(1.0, se=0.003), fake(1.0)
    # 1 % of 1.0 = 0.01 beats 2 * hypot(0.003, 0.001) = 0.0063
    assert ref.compare(fake(1.0099), b, 0.01)["passed"]
    assert not ref.compare(fake(1.0101), b, 0.01)["passed"]
    # with large standard errors two of them combined decide
    wide = fake(1.0, se=0.02)
    got = ref.compare(fake(1.05, se=0.02), wide, 0.01)
    assert got["worst"] == "all:mean_d"
    assert got["per_figure"]["all:mean_d"]["allowed"] == pytest.approx(2 * math.hypot(0.02, 0.02))
    assert got["passed"] and a["se"][0] == 0.003


def _model(true_d_at, coarse_substep_error=0.0):
    """An ensemble function whose mean d depends on the stiffness, true_d_at(m), and on
    sub-steps coarser than t_c/40 by ``coarse_substep_error`` per unit of the fraction."""

    def ensemble(overrides, seeds=ref.SEEDS, cache=None, log=None):
        m = overrides.get("contact.max_overlap")
        if overrides.get("contact.model") == "soft" and m is not None:
            fraction = overrides["contact.substep_fraction"]
            cost = 10.0 / m**0.5 / fraction
            error = coarse_substep_error * max(fraction - 0.025, 0.0)
            return fake(true_d_at(m) + error, cpu=cost)
        return fake(1.5, cpu=1.0)  # an impulse setting: far off, cheap

    return ensemble


def test_search_halves_the_overlap_until_the_stiffness_pair_agrees(monkeypatch):
    # d depends on m as 1 + 2 m: 5 % vs 2.5 % differ by 0.05 (> 1 %), 1.25 % vs 0.625 % by 0.0125
    # (> 1 % of 1.03), 0.625 vs 0.3125 by 0.006 (< 1 %)
    monkeypatch.setattr(ref, "ensemble", _model(lambda m: 1.0 + 2.0 * m))
    found = ref.reference({}, None)
    assert found["converged"]
    assert [t["max_overlap"] for t in found["tried"]] == [0.05, 0.025, 0.0125, 0.00625]
    assert found["max_overlap"] == 0.00625 and found["substep_fraction"] == ref.SUBSTEP


def test_search_that_never_converges_says_so_and_keeps_the_stiffest(monkeypatch):
    monkeypatch.setattr(ref, "ensemble", _model(lambda m: 1.0 + 50.0 * m))
    found = ref.reference({}, None)
    assert not found["converged"]
    assert len(found["tried"]) == ref.MAX_HALVINGS + 1
    assert found["max_overlap"] == 0.05 / 2 ** (ref.MAX_HALVINGS + 1)
    assert found["substep_fraction"] == ref.SUBSTEP / 2


def test_study_carries_the_stiffest_reference_to_every_field_and_picks_the_cheapest(monkeypatch):
    monkeypatch.setattr(ref, "ensemble", _model(lambda m: 1.0 + 0.1 * m))  # converged at once
    monkeypatch.setattr(ref, "preset_overlap", lambda: None)  # the default is not soft
    out = ref.study("full", cache=None, log=lambda m: None)
    assert out["reference_max_overlap"] == 0.05 and out["reference_converged"]
    assert [(f["E"], f["B"]) for f in out["fields"]] == ref.fields("full")
    searched = [f for f in out["fields"] if f["reference"]["searched_here"]]
    assert [(f["E"], f["B"]) for f in searched] == list(ref.CONVERGENCE_FIELDS)
    for f in out["fields"]:
        assert set(f["settings"]) == set(ref.settings(False)) | {"soft reference"}
        assert not f["settings"]["impulse dt_max/16"]["accurate"]  # 1.5 against ~1.005
    # every soft setting agrees with this flat model; the cheapest one wins, the settings
    # relative to the reference included (its stiffness is the same at every field)
    costs = {
        name: entry["cpu_seconds_per_run"]
        for name, entry in out["fields"][0]["settings"].items()
        if name.startswith("soft")
    }
    assert out["cheapest_accurate"]["setting"] == min(costs, key=costs.get)
    assert out["cheapest_accurate"]["setting"] == "soft 4x softer than the reference"


def test_the_reference_itself_is_the_default_when_nothing_cheaper_is_accurate(monkeypatch):
    # d = 1 + 80 m^2: converges at 1.25 % (against 0.625 %: 0.0094 < 1 %); 2.5 % is off by
    # 0.0375 (> 2 %), and every softer setting by more; sub-steps of t_c/20 add 0.025
    monkeypatch.setattr(ref, "ensemble", _model(lambda m: 1.0 + 80.0 * m * m, 1.0))
    monkeypatch.setattr(ref, "preset_overlap", lambda: 0.05)  # softer than the reference
    out = ref.study("full", cache=None, log=lambda m: None)
    assert not out["reference_stiffened_to_default"]
    assert out["reference_max_overlap"] == 0.0125 and out["reference_converged"]
    assert out["cheapest_accurate"]["setting"] == "soft reference"


def test_the_reference_is_never_softer_than_the_preset_default(monkeypatch):
    # converged at once at 5 % (flat model); a default of 1.25 % is judged against 1.25 %
    # at the reference sub-step, not against the softer converged 5 %
    monkeypatch.setattr(ref, "ensemble", _model(lambda m: 1.0 + 0.1 * m))
    monkeypatch.setattr(ref, "preset_overlap", lambda: 0.0125)
    out = ref.study("quick", cache=None, log=lambda m: None)
    assert out["reference_stiffened_to_default"]
    assert out["reference_max_overlap"] == 0.0125 and out["reference_substep_fraction"] == ref.SUBSTEP
    for f in out["fields"]:
        assert f["settings"]["soft reference"]["overrides"] == ref.soft(0.0125, ref.SUBSTEP)


def test_preset_overlap_reads_the_cluster_impact_default():
    import solver

    contact = solver.load_scene("cluster-impact").contact
    assert contact.model == "soft" and contact.stiffness == 0
    assert ref.preset_overlap() == contact.max_overlap


def test_a_population_present_in_few_runs_of_both_is_sparse_and_not_scored():
    # the B case: a few spheres touch the wall in one seed of eight in one ensemble, none in
    # the other; the deposited population's mean d exists in 1 and 0 runs
    k = ref.FIGURE_NAMES.index("deposited:mean_d")
    values = [[1.0] * N for _ in range(8)]
    few = {"values": [row[:] for row in values], "completed": 8}
    for row in few["values"]:
        row[k] = math.nan
    few["values"][6][k] = 0.05
    none = {"values": [row[:] for row in few["values"]], "completed": 8}
    none["values"][6][k] = math.nan
    for ens in (few, none):
        ens["mean"] = [1.0] * N
        ens["se"] = [0.001] * N
    few["mean"][k], few["se"][k] = 0.05, math.nan
    none["mean"][k], none["se"][k] = math.nan, math.nan
    got = ref.compare(few, none, 0.02)
    assert got["passed"] and got["per_figure"]["deposited:mean_d"]["sparse"]
    assert got["per_figure"]["deposited:mean_d"]["runs_with_figure"] == [1, 0]
    # present in five runs of one and one run of the other: the populations disagree
    for row in few["values"][:4]:
        row[k] = 0.05
    got = ref.compare(few, none, 0.02)
    assert not got["passed"] and got["worst"] == "deposited:mean_d"
    # present in most runs of both: scored as usual
    for ens in (few, none):
        for row in ens["values"][:5]:
            row[k] = 0.05
    none["mean"][k] = few["mean"][k] = 0.05
    none["se"][k] = few["se"][k] = 0.001
    assert not ref.compare(few, none, 0.02)["per_figure"]["deposited:mean_d"]["sparse"]
    assert ref.compare(few, none, 0.02)["passed"]


def test_canonical_scene_ignores_defaults_names_and_descriptions():
    import solver

    base = solver.load_scene("cluster-impact", {"seed": 3})
    same = solver.load_scene("cluster-impact", {"seed": 3, "near_field.method": "direct", "name": "x"})
    other = solver.load_scene("cluster-impact", {"seed": 3, "near_field.method": "tree"})
    assert ref.canonical_scene(base) == ref.canonical_scene(same)
    assert ref.canonical_scene(base) != ref.canonical_scene(other)
    assert ref._scene_hash(base) != ref._scene_hash(solver.load_scene("cluster-impact", {"seed": 4}))
    assert "method" not in ref.canonical_scene(base).split("[near_field]")[1].split("[")[0]


def test_stored_results_are_reused_for_the_same_sources_or_the_same_golden_record():
    now = ref.code_version()
    assert now["golden_record"] is not None
    assert ref.reusable(dict(now), now)
    assert ref.reusable({"source_fingerprint": "old", "golden_record": now["golden_record"]}, now)
    assert not ref.reusable({"source_fingerprint": "old", "golden_record": "other"}, now)
    assert not ref.reusable({"source_fingerprint": "old"}, now)


def test_the_report_case_shows_the_convergence_search_and_the_provenance(monkeypatch):
    from verify.cases import cluster_ensemble

    monkeypatch.setattr(ref, "ensemble", _model(lambda m: 1.0 + 2.0 * m))
    case = cluster_ensemble.run(quick=True)
    notes = "\n".join(case.notes)
    assert "convergence at E=1000 B=0, max_overlap 0.05" in notes and "converged" in notes
    assert notes.count("reference ensemble") == len(ref.fields("quick"))
    line = cluster_ensemble.provenance_line(
        {"key": "k", "reused": True, "completed": 8, "provenance": {"git_commit": "655b824abc", "host": "h"}}
    )
    assert "reused from the cache" in line and "655b824abc" in line


def test_a_figure_absent_in_both_ensembles_agrees_and_absent_in_one_does_not():
    k = ref.FIGURE_NAMES.index("deposited:mean_d")
    none = fake(1.0)
    none["mean"][k] = math.nan
    none["se"][k] = math.nan
    assert ref.compare(none, dict(none), 0.02)["passed"]
    got = ref.compare(none, fake(1.0), 0.02)
    assert not got["passed"] and got["worst"] == "deposited:mean_d"
    none["mean"][k] = None  # as JSON may store it
    assert ref.compare(none, dict(none), 0.02)["passed"]


def test_stored_only_marks_what_is_not_stored_and_refuses_a_missing_reference(monkeypatch, tmp_path):
    monkeypatch.setattr(ref, "STORED_ONLY", True)
    got = ref.ensemble(ref.base_overrides("quick", 1000.0), cache=tmp_path)
    assert got["missing"] and got["completed"] == 0  # nothing ran: no member file
    assert not list(tmp_path.rglob("*.json"))
    with pytest.raises(ValueError, match="stored-only"):
        ref.study("quick", cache=tmp_path, log=lambda m: None)
    # the soft ensembles stored, the impulse ones not: those are marked and left off the chart
    stored = _model(lambda m: 1.0 + 0.1 * m)

    def partly(overrides, seeds=ref.SEEDS, cache=None, log=None):
        if overrides.get("contact.model") != "impulse":
            return stored(overrides, seeds)
        return {**fake(math.nan), "missing": True, "completed": 0, "cpu_seconds_per_run": math.nan}

    monkeypatch.setattr(ref, "ensemble", partly)
    out = ref.study("full", cache=None, log=lambda m: None)
    assert "impulse, step limits" in out["missing"] and "preset default" not in out["missing"]
    assert out["cheapest_accurate"]["setting"] is not None
    ref.chart(out, tmp_path / "chart.png")
    assert (tmp_path / "chart.png").stat().st_size > 5000


def test_soft_keys_are_inert_in_an_impulse_scene_and_not_in_a_soft_one():
    import solver

    impulse = solver.load_setting("impulse")
    a = solver.load_scene("cluster-impact", {**impulse, "seed": 2})
    b = solver.load_scene("cluster-impact", {**impulse, "seed": 2, "contact.max_overlap": 0.2})
    assert ref.canonical_scene(a) == ref.canonical_scene(b)
    c = solver.load_scene("cluster-impact", {"seed": 2})
    d = solver.load_scene("cluster-impact", {"seed": 2, "contact.max_overlap": 0.2})
    assert ref.canonical_scene(c) != ref.canonical_scene(d)
    assert "max_overlap" in ref.canonical_scene(c) and "max_overlap" not in ref.canonical_scene(a)


def test_the_full_report_reads_the_stored_ensembles(monkeypatch):
    from verify.cases import cluster_ensemble

    seen = {}

    def study(quick, cache=None, log=None):
        seen["cache"] = cache
        raise RuntimeError("stop here")

    monkeypatch.setattr(ref, "study", study)
    with pytest.raises(RuntimeError):
        cluster_ensemble.run(quick=False)
    assert seen["cache"] == cluster_ensemble.STORED and (cluster_ensemble.STORED / "README.md").is_file()
    with pytest.raises(RuntimeError):
        cluster_ensemble.run(quick=True)
    assert seen["cache"] is None  # the quick study computes its own, in the run


def test_chart_draws_a_study_read_back_from_json(monkeypatch, tmp_path):
    import json

    from verify.common import plain

    monkeypatch.setattr(ref, "ensemble", _model(lambda m: 1.0 + 0.1 * m))
    monkeypatch.setattr(ref, "preset_overlap", lambda: None)
    out = ref.study("full", cache=None, log=lambda m: None)
    out["fields"][0]["settings"]["paper-literal"]["score"] = math.inf  # as a one-sided population scores
    back = json.loads(json.dumps(plain(out), allow_nan=False))
    ref.case_chart({"data": {"study": back}}, tmp_path)
    assert (tmp_path / "wp_cluster_reference.png").stat().st_size > 5000


def test_stored_only_with_nothing_stored_is_a_one_line_error(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "verify.studies.reference", "quick", "--stored-only"]
        + ["--cache", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "stored-only" in proc.stderr and str(tmp_path) in proc.stderr
