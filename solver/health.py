"""Is a finished run believable? Blow-up detection from the run's own measures, and the
memory a scene needs before anything is allocated.

:func:`diverged` judges a :class:`~solver.result.RunResult` that ended ``done``: it
returns a one-line reason when the run blew up without tripping the step loop's own
guards (NaN, a speed above 1e12 m/s, dt below its floor), else ``None``. ``solver.run``
then ends the run ``failed`` with that reason (``complete = False``), so a blow-up is
never reported as done, and a sweep records a ``failed`` row.

Three measures, each against a limit far beyond what an ordinary run reaches:

* **Energy drift** ``drift_max / E_avail`` (the ledger's largest |total - work - E0|,
  docs/model.md §9) above :data:`DRIFT_LIMIT` (second-order or implicit methods) or
  :data:`DRIFT_LIMIT_FIRST_ORDER` (``euler``, whose energy grows by design).
* **Wall penetration** (largest over the run, in radii) above :data:`PENETRATION_LIMIT`.
* **Kinetic energy** (largest ledger row, and the final state) above :data:`ENERGY_LIMIT`
  times ``E_avail``, i.e. speeds beyond what the scene's energy allows.

``E_avail`` is the energy the scene can legitimately put into motion: the sum of the
absolute initial energy terms of the ledger (kinetic, near field, spring, field,
penalty, contact), plus an upper bound of the electric field's work, sum over the
particles of |q| sum_k |E_k| L_k, where L_k is how far a particle can move along axis k:
inside the box between ``E_from_x`` and the wall (and the removal window in y, z) where
the scene bounds the field region that way, else the distance T (v0 + a T) that the
fastest initial speed v0 and the field's acceleration a = |q||E|/m alone give in the
duration T.

Ordinary values, measured (2026-12) on every preset with each integrator (adaptive-phi,
fixed-phi, euler, verlet, boris), with ``contact.rule = "paper"``, ``contact.solver =
"single-pass"``, the named settings (``paper-literal``, ``no-step-limits``, soft contacts
with ``respa``) at dt_max 1e-4 .. 1e-2, and on the full ``cluster-impact`` (1000
particles, 1 s) at E = 0, 1000, 1e4 N/C with the default setting, ``paper-literal``,
``no-step-limits`` and soft contacts, and at E = 1e5 (default and paper-literal):

============================  ===================================  ======================
measure                       largest ordinary value               blow-ups (issue 11)
============================  ===================================  ======================
drift / E_avail, 2nd order    0.16 (paper-literal: wall-impact;    2.5e3 (cluster-impact,
or implicit                   cluster-impact at E = 1e5); default  alpha1 = 1e12)
                              setting: 8e-4 (cluster, E = 1e4),
                              0.04 (E = 1e5)
drift / E_avail, euler        0.11 (gyration)                      5.8e7 (spring pair,
                                                                   k = 1e7, dt0 = 0.01)
wall penetration (radii)      2.2 (paper-literal, E = 1e5), 1.1    8.4e3 (alpha1 = 1e12)
                              (paper-literal, E = 1e4), 0.52
                              (paper rule, stack); default: 0.34
                              (cluster, E = 1e5), 0.001 (E = 1e4)
kinetic energy / E_avail      1.0 (all of it kinetic: head-on,     -
                              wall-impact); cluster 0.91
============================  ===================================  ======================

The limits, :data:`DRIFT_LIMIT` = 10 (60x the largest ordinary value),
:data:`DRIFT_LIMIT_FIRST_ORDER` = 100 (900x), :data:`PENETRATION_LIMIT` = 20 radii (9x
the paper-literal scheme at E = 1e5, 18x at E = 1e4, 60x the default at E = 1e5) and
:data:`ENERGY_LIMIT` = 1000 (1000x; speeds 30x what the energy allows) sit far above
every ordinary run and far below the blow-ups; ``tests/test_reliability_health.py`` checks
both. Pair overlap is not used: measured in radii it cannot exceed 2 for equal spheres
(coincident centres), and the paper's contact rule reaches 2.0 on the ordinary stack
scene, so it tells nothing a blow-up has that an ordinary (if poor) run lacks.
"""

from __future__ import annotations

import math
import os
import resource
import warnings
from pathlib import Path

import numpy as np

#: relative energy drift (of E_avail) beyond which a second-order or implicit run diverged
DRIFT_LIMIT = 10.0
#: the same for the first-order explicit Euler method (its energy grows every step)
DRIFT_LIMIT_FIRST_ORDER = 100.0
FIRST_ORDER_METHODS = ("euler",)
#: wall penetration (in particle radii, largest over the run) beyond which a run diverged
PENETRATION_LIMIT = 20.0
#: kinetic energy beyond this many times E_avail: speeds the scene's energy cannot give
ENERGY_LIMIT = 1000.0


class SolverWarning(UserWarning):
    """A warning of the solver about a run's result (e.g. a step too coarse for the physics)."""


def emit_warnings(result) -> None:
    """Send the run's warnings (``result.warnings``) through Python's :mod:`warnings` as
    :class:`SolverWarning`, so that a notebook or script sees them too."""
    for line in result.warnings:
        warnings.warn(line, SolverWarning, stacklevel=4)  # the caller of solver.run


def _scene_particles(scene):
    """(count, masses, charges, initial speeds) of the scene as generated."""
    p = scene.particles
    if p.generator == "rsa-sphere":
        n = p.count
        radii = np.full(1, p.radius)
        charges = np.full(1, p.charge)
        speeds = np.full(1, math.sqrt(sum(v * v for v in p.velocity)))
    else:
        n = len(p.positions)
        radii = np.asarray(p.radii, float) if p.radii else np.full(1, p.radius)
        charges = np.asarray(p.charges, float) if p.charges else np.full(1, p.charge)
        vel = np.asarray(p.velocities, float) if p.velocities else np.asarray([p.velocity], float)
        speeds = np.linalg.norm(vel, axis=1)
    masses = p.density * 4.0 / 3.0 * math.pi * radii**3
    return n, masses, charges, speeds


def field_work_bound(scene) -> float:
    """An upper bound (J) of the work the electric field can do on all particles in the run."""
    if scene.field is None or not any(scene.field.E):
        return 0.0
    n, masses, charges, speeds = _scene_particles(scene)
    q = float(np.abs(charges).max())
    m = float(masses.min())
    E = [abs(float(e)) for e in scene.field.E]
    T = float(scene.duration)
    a = q * math.sqrt(sum(e * e for e in E)) / m
    free = T * (float(speeds.max()) + a * T)
    lengths = [free, free, free]
    w = scene.wall
    if w is not None:
        lengths[1] = lengths[2] = min(free, w.window)
        edge = scene.field.E_from_x
        if edge is not None and w.facing == -1 and edge < w.x:
            lengths[0] = min(free, w.x - edge + 2.0 * float(scene.particles.radius))
    return n * q * sum(e * length for e, length in zip(E, lengths, strict=True))


def available_energy(result) -> float:
    """E_avail (J): the initial energy terms' magnitudes plus the field's work bound."""
    cols = result.ledger["columns"]
    rows = np.asarray(result.ledger["rows"], float)
    stop = cols.index("total")
    initial = float(np.abs(rows[0, 1:stop]).sum()) if rows.size else 0.0
    return initial + field_work_bound(result.scene)


def measures(result) -> dict:
    """The three measures :func:`diverged` judges (see the module docstring)."""
    e_avail = max(available_energy(result), 1e-300)
    cols = result.ledger["columns"]
    rows = np.asarray(result.ledger["rows"], float)
    kinetic = float(rows[:, cols.index("kinetic")].max()) if rows.size else 0.0
    if result.velocities.size:
        final = 0.5 * result.masses * np.einsum("ij,ij->i", result.velocities, result.velocities)
        kinetic = max(kinetic, float(final.sum()))
    return {
        "drift": float(result.ledger["drift_max"]) / e_avail,
        "penetration": float(result.overlap["run_max_wall_penetration"]),
        "kinetic": kinetic / e_avail,
        "e_avail": e_avail,
    }


def diverged(result) -> str | None:
    """A one-line reason why a finished run is not believable (it blew up), or None."""
    m = measures(result)
    method = result.scene.integrator.method
    limit = DRIFT_LIMIT_FIRST_ORDER if method in FIRST_ORDER_METHODS else DRIFT_LIMIT
    at = f"(t = {result.t:.6g} s)"
    if not all(math.isfinite(v) for v in m.values()):
        return f"diverged: the energy ledger is not finite {at}"
    if m["penetration"] > PENETRATION_LIMIT:
        return (
            f"diverged: particles went {m['penetration']:.3g} radii into the wall (limit "
            f"{PENETRATION_LIMIT:g}) {at}; the step is too large for the forces "
            f"(try a smaller integrator.dt_max)"
        )
    if m["drift"] > limit:
        return (
            f"diverged: the energy ledger drifted by {m['drift']:.3g} times the energy the scene "
            f"can supply (limit {limit:g} for '{method}') {at}; the integrator is unstable at "
            f"this step (try a smaller dt or another method)"
        )
    if m["kinetic"] > ENERGY_LIMIT:
        return (
            f"diverged: kinetic energy {m['kinetic']:.3g} times what the scene can supply (limit "
            f"{ENERGY_LIMIT:g}) {at}: speeds beyond the scene's energy"
        )
    return None


# ---------------------------------------------------------------------- memory

#: bytes per particle a run needs at its peak, with margin: the state, the integrator's
#: and the contact model's arrays, the cell list and the RSA packing (peak RSS measured
#: 0.6 kB per particle on cluster-impact with 40 000 free particles, 1.1 kB with 20 000
#: pressed on the wall by E = 1e4; 4 kB leaves room for a dense deposit's contacts)
BYTES_PER_PARTICLE = 4096
#: the interpreter, numpy, numba and the compiled kernels (about 150 MB resident)
BYTES_FIXED = 256 * 2**20


def available_memory() -> int:
    """Bytes this process may still allocate: the least of the free memory of the machine
    (MemAvailable), the cgroup's limit less its usage and the address-space limit less
    what the process maps already."""
    limits = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                limits.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    for maxf, curf in (
        ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
        ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
    ):
        try:
            top = Path(maxf).read_text().strip()
            if top != "max" and int(top) < 2**60:
                limits.append(int(top) - int(Path(curf).read_text().strip()))
            break
        except (OSError, ValueError):
            continue
    try:
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            used = 0
            for line in Path(f"/proc/{os.getpid()}/status").read_text().splitlines():
                if line.startswith("VmSize:"):
                    used = int(line.split()[1]) * 1024
            limits.append(soft - used)
    except (OSError, ValueError):
        pass
    return max(min(limits), 0) if limits else 2**62


def memory_problem(count: int, key: str = "particles.count", available: int | None = None) -> str | None:
    """A one-line refusal when ``count`` particles would not fit in memory, else None."""
    need = BYTES_FIXED + BYTES_PER_PARTICLE * int(count)
    have = available_memory() if available is None else available
    if need <= have:
        return None
    most = max((have - BYTES_FIXED) // BYTES_PER_PARTICLE, 0)
    return (
        f"scene key '{key}' = {count}: needs about {_size(need)} of memory, {_size(have)} is "
        f"available here; allowed: at most about {most} particles on this machine"
    )


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1024 or unit == "PB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024.0
    return f"{n:.1f} PB"  # pragma: no cover
