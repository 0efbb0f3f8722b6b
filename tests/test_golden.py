"""The solver's results against the golden record frozen before the restructure.

``tests/golden/record.py`` lists the cases (every preset, a 200-particle cluster-impact
at E = 0, 1000, 10^4 and with B, the paper-literal and single-pass variants, and each
integrator) and the frozen quantities (figures of merit of both populations, step
statistics, final positions and velocities, the energy ledger, the step series).
Every row must match to 1e-12 relative; the cluster rows are chaotic, so in practice
this asks for bit-identical arithmetic. A fix that changes a row on purpose is named in
``INTENDED_CHANGES`` with the reason, and for those rows the test asserts that the
result did change (so the entry cannot outlive the change).
"""

import numpy as np
import pytest

from tests.golden import record

GOLDEN = record.load()

#: row -> the fix that changes it on purpose
INTENDED_CHANGES: dict[str, str] = {}


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    if a.shape != b.shape or a.dtype.kind != b.dtype.kind:
        return False
    if a.dtype.kind in "fc":
        return bool(np.all((a == b) | (np.abs(a - b) <= 1e-12 * np.maximum(np.abs(a), np.abs(b)))
                           | (np.isnan(a) & np.isnan(b))))
    return bool(np.array_equal(a, b))


@pytest.mark.parametrize("case", sorted(record.CASES))
def test_golden_record(case):
    now = record.snapshot(record.run_case(case))
    frozen = GOLDEN[case]
    differing = [key for key in frozen if not _close(np.asarray(now[key]), frozen[key])]
    if case in INTENDED_CHANGES:
        assert differing, f"{case}: listed as changed by '{INTENDED_CHANGES[case]}' but unchanged"
    else:
        assert not differing, f"{case}: {differing} differ from the golden record"
