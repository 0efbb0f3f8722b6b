"""The compiled kernels against the same code run as plain Python (``NUMBA_DISABLE_JIT=1``).

With the JIT disabled every kernel and every law runs as the readable Python it is
written in: the slow reference implementation. Small scenes that touch the near
field, fields, the wall, impulsive and soft contacts with friction must give the same
result both ways (to 1e-9 relative: fastmath reassociates sums in the compiled code, so bit
identity is not expected). The iterations run to round-off (TOL and the contact passes'
tolerance 1e-13): at the default tolerances a different last bit can stop an iteration one
pass earlier and the runs differ by about the tolerance, which says nothing about the code.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

CODE = """
import json, solver
out = {}
for name, over in (("cluster-impact", {"particles.count": 12, "particles.sphere_radius": 0.25,
                                       "duration": 0.03, "particles.center": [5.6, 0, 0],
                                       "integrator.tol": 1e-13, "contact.pass_tolerance": 1e-13,
                                       "contact.position_tolerance": 0.0, "contact.max_passes_load": 200}),
                   ("stack", {"duration": 0.02}), ("sliding", {"duration": 0.02}),
                   ("gyration", {"integrator.method": "boris", "duration": 0.02, "integrator.dt0": 0.002}),
                   # apart by 1e-4 m: spheres that touch exactly begin their contact at a speed
                   # that depends on the last bit of a + x - wall (fastmath may reassociate it)
                   ("stack-soft", {"contact.model": "soft", "integrator.method": "respa", "duration": 0.01,
                                   "contact.approach_speed": 5.0, "field.E": [1e4, 300.0, 0.0],
                                   "particles.positions": [[5.9499, 0, 0], [5.8498, 0, 0], [5.7497, 0, 0]]})):
    name, preset = (name, name.removesuffix("-soft"))
    r = solver.run(solver.load_scene(preset, over))
    out[name] = {"positions": r.positions.tolist(), "velocities": r.velocities.tolist(),
                 "accepted": r.steps["accepted"], "status": r.status}
print(json.dumps(out))
"""


def _run(disable: bool) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "NUMBA_DISABLE_JIT": "1" if disable else "0"}
    out = subprocess.run(
        [sys.executable, "-c", CODE], capture_output=True, text=True, env=env, check=True, timeout=600
    )
    return json.loads(out.stdout)


def test_plain_python_equals_the_compiled_run():
    compiled, plain = _run(False), _run(True)
    assert compiled.keys() == plain.keys()
    for name in compiled:
        a, b = compiled[name], plain[name]
        assert a["status"] == b["status"] == "done", name
        assert a["accepted"] == b["accepted"], name
        for key in ("positions", "velocities"):
            x, y = np.asarray(a[key]), np.asarray(b[key])
            # the cluster's 88 steps of dense contact solves amplify round-off (to about 1e-9 of
            # the velocities); a wrong branch or formula would differ by far more
            rtol, atol = (1e-7, 1e-8) if name == "cluster-impact" else (1e-9, 1e-10)
            np.testing.assert_allclose(x, y, rtol=rtol, atol=atol, err_msg=f"{name} {key}")
