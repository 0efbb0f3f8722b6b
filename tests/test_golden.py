"""The solver's results against the golden records (``tests/golden/record.py``).

The cases: every preset, a 200-particle cluster-impact at E = 0, 1000, 10^4 and with B,
the paper-literal and single-pass variants, and each integrator. The frozen quantities:
figures of merit of both populations, step statistics, final positions and velocities,
the energy ledger, the step series; every one must match to 1e-12 relative (the cluster
rows are chaotic, so in practice this asks for bit-identical arithmetic).

* ``golden.npz``: the current record; every row must match it.
* ``golden-before.npz``: the record made before the solver restructure (issue 8). The
  restructure itself left every row bit-identical; the rows that the fixes made with it
  changed on purpose are named in ``INTENDED_CHANGES`` with the fix, and for those the
  test asserts that they do differ from the old record (so no entry outlives its change).
  Every other row must still match the old record. Rows added since (the soft-contact
  rows) are checked against ``golden.npz`` only.
"""

import numpy as np
import pytest

from tests.golden import record

GOLDEN = record.load(record.GOLDEN)
BEFORE = record.load(record.BEFORE)

_STOP = (
    "a kinetic slide that reverses within a step is located there and the static test applied "
    "from the stop on (issue 8)"
)
_LIMITS = (
    "the impulse model's physical step limits, on by default (closing displacement per step, friction "
    "stops resolved by enough steps; issue 9)"
)
#: row -> the fix that changed it on purpose since golden-before.npz
INTENDED_CHANGES: dict[str, str] = {
    "gyration-boris": "Boris: one rotation per step between two half kicks, the standard pusher (issue 8)",
    "spring-pair": f"{_STOP}; {_LIMITS}",
    "spring-pair-verlet": _STOP,
    "sliding-euler": _STOP,
    "cluster200-E0": f"{_STOP}; {_LIMITS}",
    "cluster200-E1000": f"{_STOP}; {_LIMITS}",
    "cluster200-E1e4": f"{_STOP}; {_LIMITS}",
    "cluster200-E1e4-B100": _LIMITS,
    "cluster200-single-pass": f"{_STOP}; {_LIMITS}",
    "head-on": _LIMITS,
    "sliding": _LIMITS,
    "wall-impact": _LIMITS,
    "cluster200-paper-literal": (
        "the cell list is sized for the detection kernel's margin 2 A_max dt^2 (a pair two "
        "cells apart could be missed; found by the brute-force check): candidates come "
        "in another order, and the paper's one-pass sum changes in the last bits"
    ),
}


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if a.dtype.kind in "fc":
        return bool(
            np.all(
                (a == b)
                | (np.abs(a - b) <= 1e-12 * np.maximum(np.abs(a), np.abs(b)))
                | (np.isnan(a) & np.isnan(b))
            )
        )
    return bool(np.array_equal(a, b))


def _differing(now: dict, frozen: dict) -> list[str]:
    return [key for key in frozen if not _close(np.asarray(now[key]), frozen[key])]


@pytest.mark.parametrize("case", sorted(record.CASES))
def test_golden_record(case):
    now = record.snapshot(record.run_case(case))
    assert not _differing(now, GOLDEN[case]), (
        f"{case}: {_differing(now, GOLDEN[case])} differ from golden.npz"
    )
    if case not in BEFORE:  # a row added after the restructure (the soft-contact rows)
        return
    before = _differing(now, BEFORE[case])
    if case in INTENDED_CHANGES:
        assert before, f"{case}: listed as changed by '{INTENDED_CHANGES[case]}' but equal to the old record"
    else:
        assert not before, f"{case}: {before} differ from the record made before the restructure"
