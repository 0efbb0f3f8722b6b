"""``sweep plot`` on a results file written without running the solver, and the chart rules
that can be checked without looking: lines never cross an empty decade of |E|."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest
from sweep_common import SMALL

from sweep.grid import parse_sweep
from sweep.plot import _choose, _segments, plot_results
from sweep.point import RESULT_FLOATS
from sweep.store import Store


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    sweep = parse_sweep(tomllib.loads(SMALL), SMALL)
    path = tmp_path_factory.mktemp("charts") / "r.h5"
    store = Store(path, sweep)
    rng = np.random.default_rng(1)
    for point in sweep.points:
        row = {key: 0.5 for key in RESULT_FLOATS}
        row.update(
            {
                "status": "done",
                "message": "",
                "version": "test",
                "fom_count": 40.0,
                "fom_removed": 0.0,
                "dep_count": 30.0,
                "fom_d_tar": 2.0,
                "t_end": 0.04,
            }
        )
        pos = np.column_stack([np.full(40, 5.95), rng.normal(0, 0.5, 40), rng.normal(0, 0.5, 40)])
        pos[30:, 0] = 5.0  # ten free particles a metre from the wall
        store.write_row(point, row, pos, 0, "host", 1)
    store.close()
    return path


def test_lines_join_only_neighbouring_decades():
    runs = _segments(np.array([0.0, 1.0, 10.0, 1000.0, 10000.0]))
    assert [(r.start, r.stop) for r in runs] == [(0, 3), (3, 5)]
    assert [(r.start, r.stop) for r in _segments(np.array([0.0, 1000.0]))] == [(0, 1), (1, 2)]


def test_plot_writes_both_charts_and_picks_the_range_ends(results, tmp_path):
    written = plot_results(results, tmp_path)
    assert [p.name for p in written] == ["figures_of_merit.png", "deposits.png"]
    assert all(p.stat().st_size > 20_000 for p in written)
    import sweep
    from sweep.table import with_derived

    done = with_derived(sweep.load(results), results)
    done["E_mag"] = np.linalg.norm(done[["E_x", "E_y", "E_z"]].to_numpy(float), axis=1)
    chosen = _choose(done, None)
    assert chosen["E_mag"].min() == 0.0 and chosen["E_mag"].max() == 10000.0 and len(chosen) == 6
