"""``python -m sweep table`` on a results file written without running the solver: the
grouped view (mean +- SE, units, 100 columns), --replicas, --columns, --csv, a closed pipe."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
from sweep_common import ENV, SMALL

from sweep.grid import parse_sweep
from sweep.point import RESULT_FLOATS
from sweep.store import Store
from sweep.table import mean_se, number, table

SWEEP = parse_sweep(__import__("tomllib").loads(SMALL), SMALL)


def _row(point, k: int) -> dict:
    row = {key: 0.0 for key in RESULT_FLOATS}
    row.update({"status": "done", "message": "", "version": "test"})
    # replica 0 and 1 of each grid point: 0.5 and 0.7 -> mean 0.6, SE 0.1
    row["fom_deposition_fraction"] = 0.5 + 0.2 * point.replica
    row["fom_count"], row["fom_removed"], row["dep_count"] = 38.0, 2.0, 30.0 + 2 * point.replica
    row["fom_mean_x"] = 5.9 - 0.02 * point.replica  # wall at x = 6 facing -x: thickness 0.1, 0.12
    row["dep_mean_x"] = 5.95
    row["fom_std_x"], row["fom_mean_d"], row["fom_d_tar"] = 0.05, 0.3 + 0.01 * k, 2.0
    row["t_end"], row["wall_time_s"] = 0.04, 0.01
    return row


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    path = tmp_path_factory.mktemp("table") / "r.h5"
    store = Store(path, SWEEP)
    for k, point in enumerate(SWEEP.points):
        store.write_row(point, _row(point, k), np.zeros((38, 3)), 0, "host", 1)
    store.close()
    return path


def sweep_table(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "sweep", "table", *map(str, args)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
        **kw,
    )


def test_grouped_view_fits_100_columns_with_units_and_mean_se(results):
    text = table(results, width=100)
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= 100
    assert lines[0].startswith("r.h5: 12 points, 12 done; 6 grid points x 2 replicas; N = 40")
    head, units = lines[2], lines[3]
    for name in ("|E|", "restitution", "within d_tar", "on wall", "thickness", "std x", "mean d"):
        assert name in head
    assert "[N/C]" in units and "[m]" in units and "[-]" in units
    body = lines[5:11]
    assert len(body) == 6
    # within d_tar 0.6 +- 0.1; on wall (30, 32)/40 = 0.775 +- 0.025; thickness 0.11 +- 0.01
    assert all("0.60" in row and "0.10" in row for row in body)
    assert all("0.775" in row and "0.025" in row for row in body)
    assert all("0.110" in row and "0.010" in row for row in body)
    assert "0.8" in body[0] and "0.5/0.2/10" in body[1]
    assert "mean ± standard error" in text


def test_replicas_columns_and_csv(results):
    lines = table(results, replicas=True, width=100).splitlines()
    assert sum(" done " in line for line in lines) == 12
    text = table(results, columns=["fom_mean_x", "dep_thickness", "wall_time_s"], width=100)
    assert "mean x" in text and "dep thickness" in text and "wall_time_s" in text and "[s]" in text
    csv = pd.read_csv(__import__("io").StringIO(table(results, csv=True)))
    assert len(csv) == 6 and list(csv["done"]) == [2] * 6
    assert csv["fom_deposition_fraction_mean"].to_numpy() == pytest.approx(0.6)
    assert csv["fom_deposition_fraction_se"].to_numpy() == pytest.approx(0.1)
    assert csv["thickness_mean"].to_numpy() == pytest.approx(0.11)
    every = pd.read_csv(__import__("io").StringIO(table(results, csv=True, every=True)))
    assert len(every) == 12 and "fom_deposition_fraction" in every.columns and "E_x" in every.columns


def test_cli_bad_column_and_closed_pipe(results):
    proc = sweep_table(results, "--columns", "fom_mean_x,nonsense")
    assert proc.returncode == 2 and "nonsense" in proc.stderr and "Traceback" not in proc.stderr
    # the reader is gone before the table is written (``sweep table --csv | head`` after head
    # has exited): no BrokenPipeError traceback, a quiet exit
    p = subprocess.Popen(
        [sys.executable, "-m", "sweep", "table", str(results), "--csv", "--all"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=ENV,
    )
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=60) == 0 and "Traceback" not in err and "BrokenPipe" not in err, err


def test_numbers_at_the_precision_the_error_allows():
    assert mean_se(0.6633, 0.0231, 4) == ("0.663", "0.023")
    assert mean_se(0.9433, 0.0088, 4) == ("0.943", "0.009")
    assert mean_se(401.2, 12.3, 3) == ("401", "12")
    assert mean_se(0.5, 0.0, 3) == ("0.5", "")
    assert mean_se(0.5, math.nan, 1) == ("0.5", "")
    assert mean_se(math.nan, 0.1, 3) == ("-", "")
    assert number(10000.0) == "10000" and number(0.123456) == "0.1235" and number(1.5e-7) == "1.500e-07"
    assert number(math.inf) == "inf"
