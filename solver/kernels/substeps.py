"""The sub-step loop of the soft contact model [docs/model.md §10].

One call advances the particles by up to ``n`` velocity-Verlet sub-steps of length h
under the fast forces: soft pair contacts over a Verlet neighbour list and soft wall
contacts (``kernels.soft.contact_forces``), q E inside its region, and (``rotate``) the
Boris rotation about B. It stops early, after a completed sub-step, when a particle has
moved more than ``rebuild_at`` since the list was built (the caller rebuilds the list and
calls again).

Shapes: R, V, F (3, N); per-particle arrays (N,); pair arrays (M,). Units: SI.
``stats`` (4,): [contact work (J), largest pair overlap (fraction of the smaller radius),
largest wall penetration (fraction of the radius), sub-steps done].
"""

from __future__ import annotations

from ..laws import lorentz
from .integrate import boris_rotate, drift_mean
from .jit import jit, law
from .soft import contact_forces

_in_field_region = law(lorentz.in_field_region)


@jit
def substeps(
    n,
    h,
    R,
    V,
    radius,
    mass,
    inv_mass,
    charge,
    ex,
    ey,
    ez,
    x_from,
    electric_on,
    bx,
    by,
    bz,
    rotate,
    pi,
    pj,
    p_active,
    p_damping,
    p_xi,
    p_sliding,
    wall_on,
    wall_x,
    facing,
    w_active,
    w_damping,
    w_xi,
    w_sliding,
    k_n,
    k_t,
    k_n_wall,
    k_t_wall,
    tangential_damping,
    e0,
    e_min,
    v_star,
    zeta_table,
    e_low,
    e_high,
    mu_s,
    mu_d,
    R_build,
    rebuild_at,
    Fc,
    stats,
    V_half,
    R_old,
    F_old,
    V_pred,
    start_i,
    start_J,
):
    """Advance (R, V) by up to n sub-steps: kick h/2, (rotate about B by h,) drift, fast
    forces, kick h/2. ``Fc`` holds the contact forces at the current state on entry and
    on exit. Returns the number of sub-steps done (< n when the list must be rebuilt)."""
    count = radius.size
    limit2 = rebuild_at * rebuild_at
    for s in range(n):
        # one pass: the first half kick, the drift, and the end-of-step velocity the
        # dashpot will see (predicted with this force)
        for i in range(count):
            w = 0.5 * h * inv_mass[i]
            q = charge[i] * _in_field_region(R[0, i], x_from) if electric_on else 0.0
            for d in range(3):
                R_old[d, i] = R[d, i]
                F_old[d, i] = Fc[d, i]
            ax = w * (Fc[0, i] + q * ex)
            ay = w * (Fc[1, i] + q * ey)
            az = w * (Fc[2, i] + q * ez)
            V[0, i] += ax
            V[1, i] += ay
            V[2, i] += az
            if not rotate:
                R[0, i] += h * V[0, i]
                R[1, i] += h * V[1, i]
                R[2, i] += h * V[2, i]
            V_pred[0, i] = V[0, i] + ax
            V_pred[1, i] = V[1, i] + ay
            V_pred[2, i] = V[2, i] + az
        if rotate:
            for i in range(count):
                for d in range(3):
                    V_half[d, i] = V[d, i]
            boris_rotate(V, charge, inv_mass, bx, by, bz, h)
            drift_mean(R_old, V_half, V, h, R)
            for i in range(count):
                for d in range(3):
                    V_pred[d, i] += V[d, i] - V_half[d, i]
        work = 0.0
        events = contact_forces(
            R,
            V_pred,
            radius,
            mass,
            pi,
            pj,
            p_active,
            p_damping,
            p_xi,
            p_sliding,
            wall_on,
            wall_x,
            facing,
            w_active,
            w_damping,
            w_xi,
            w_sliding,
            k_n,
            k_t,
            k_n_wall,
            k_t_wall,
            tangential_damping,
            e0,
            e_min,
            v_star,
            zeta_table,
            e_low,
            e_high,
            mu_s,
            mu_d,
            h,
            Fc,
            start_i,
            start_J,
            stats,
        )
        moved = 0.0
        for i in range(count):
            w = 0.5 * h * inv_mass[i]
            q = charge[i] * _in_field_region(R[0, i], x_from) if electric_on else 0.0
            for d in range(3):
                work += 0.5 * (F_old[d, i] + Fc[d, i]) * (R[d, i] - R_old[d, i])
            V[0, i] += w * (Fc[0, i] + q * ex)
            V[1, i] += w * (Fc[1, i] + q * ey)
            V[2, i] += w * (Fc[2, i] + q * ez)
            mx = R[0, i] - R_build[0, i]
            my = R[1, i] - R_build[1, i]
            mz = R[2, i] - R_build[2, i]
            moved = max(moved, mx * mx + my * my + mz * mz)
        for e in range(events):
            i = start_i[e]
            for d in range(3):
                v_before = V[d, i]
                V[d, i] = v_before + start_J[d, e] * inv_mass[i]
                work += start_J[d, e] * 0.5 * (v_before + V[d, i])
        stats[0] += work
        stats[3] += 1.0
        if moved > limit2:
            return s + 1
    return n
