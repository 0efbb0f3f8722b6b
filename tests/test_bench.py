"""The benchmark scripts run and their schedule replay is right on cases with known answers.

(Speed itself is measured by the scripts, never asserted: the machines are shared.)
"""

import numpy as np
import pytest

from solver.bench import scene_benchmark
from solver.bench_kernels import kernel_benchmark
from solver.scene import load_setting
from sweep.bench import DISPATCH_LATENCY, replay

PAPER_LITERAL = load_setting("paper-literal")


def test_kernel_benchmark_reports_all_three_implementations():
    out = kernel_benchmark(sizes=(300,), repeats=1)
    row = out["sizes"][300]
    for key in ("kernel_ns_per_pair", "rebound_ns_per_pair", "numpy_ns_per_pair"):
        assert row[key] > 0
    assert out["kernel_ns_per_pair"] == row["kernel_ns_per_pair"]


def test_scene_benchmark_default_and_paper_literal_run():
    for overrides in ({}, PAPER_LITERAL):
        out = scene_benchmark(0.01, {"particles.count": 50, **overrides})
        assert out["status"] == "done" and out["accepted"] > 0
        parts = [out[k] for k in ("near_field_kernel_s", "contact_detection_s", "contact_solve_s", "rest_s")]
        assert all(p >= 0 for p in parts) and sum(parts) <= out["wall_s"]
        assert out["near_field_kernel_s"] > 0 and out["force_evaluations"] >= out["accepted"]
        assert 0 < out["cpu_s"] <= 2 * out["wall_s"] + 0.1  # one thread: CPU time ~ wall time


def test_replay_equal_costs_static_is_perfect_and_dynamic_pays_the_dispatch():
    costs = np.ones(8)
    static = replay(costs, costs, ranks=16, per_rank=10, write_cost=0.0, dynamic=False)
    assert static["efficiency"] == pytest.approx(1.0, abs=0.06)  # costs jitter +-10 %
    dynamic = replay(costs, costs, ranks=16, per_rank=10, write_cost=0.0, dynamic=True)
    assert 1.0 - 20 * DISPATCH_LATENCY < dynamic["efficiency"] <= 1.0


def test_replay_writer_bound_when_rows_cost_more_than_points():
    # 64 ranks finishing a 1 s point each second, each row costing the writer 0.1 s:
    # the writer needs 6.4 s per second of work, so the makespan is set by writing.
    costs = np.ones(4)
    out = replay(costs, costs, ranks=64, per_rank=10, write_cost=0.1, dynamic=True)
    assert out["makespan_s"] >= 64 * 10 * 0.1
    assert out["efficiency"] < 0.2


def test_replay_dynamic_beats_static_on_uneven_costs():
    costs = np.array([0.1, 0.1, 0.1, 3.0])
    est = costs.copy()
    dyn = replay(costs, est, ranks=32, per_rank=10, write_cost=0.0, dynamic=True)
    sta = replay(costs, est, ranks=32, per_rank=10, write_cost=0.0, dynamic=False)
    assert dyn["efficiency"] > sta["efficiency"]


def test_tree_scaling_benchmark_runs_and_reports_its_figures():
    from solver.bench_tree import scaling_benchmark, table

    out = scaling_benchmark(sizes=(300, 1000), direct_max_n=1000, rebound_max_n=300)
    assert [r["n"] for r in out["rows"]] == [300, 1000]
    for r in out["rows"]:
        assert r["error_median"] <= 1e-3 and 0.0 < r["theta"] < 1.0
        assert r["tree_s"] > 0 and r["direct_s"] > 0
    g = out["rows"][0]["gravity"]
    assert g["rebound_error_median"] <= 1e-3 and g["solver_error_median"] <= 1e-3
    assert g["rebound_s"] > 0 and g["solver_s"] > 0
    assert len(table(out)) == 2 + 2


def test_tree_crossover_interpolates_where_the_tree_becomes_faster():
    from solver.bench_tree import crossover

    rows = [
        {"n": 1000, "tree_s": 2.0, "direct_s": 1.0, "direct_measured": True},
        {"n": 4000, "tree_s": 4.0, "direct_s": 16.0, "direct_measured": True},
    ]
    # log(t/d) goes from log 2 to log 1/4: zero at a third of the way in log N
    assert crossover(rows) == pytest.approx(1000 * 4 ** (1 / 3))
    assert crossover(rows[:1]) is None


def test_tree_benchmark_command_prints_its_table_with_too_few_sizes_for_a_slope(capsys):
    from solver import bench_tree

    assert bench_tree.main(["--max-n", "1000", "--rebound-max-n", "0"]) == 0
    out = capsys.readouterr().out
    assert "| 1,000 |" in out and "tree - (N >= 10^4)" in out
