"""Impulse kernels of the contact rules [docs/model.md §3, 4]: targets, sequential impulses.

Conventions (``solver/laws/contact.py``): for contact k between particles i = ci[k]
and j = cj[k] (j = -1: the wall), n_k points from i to j (into the wall); the closing
speed c = (v_i - v_j) . n is positive when approaching; a normal impulse P >= 0 acts
as -P n on i and +P n on j; the friction impulse T (a vector in the tangent plane)
acts as +T on i and -T on j.

Shapes: R, V, A (accelerations F/m) are (3, N); per-contact arrays are (M,).
"""

from __future__ import annotations

import math

from ..laws import contact as laws
from .jit import jit, law

_restitution = law(laws.restitution)
_bounce_speed = law(laws.bounce_speed)
_paper_normal_impulse = law(laws.paper_normal_impulse)
_cone_limit = law(laws.cone_limit)
_sticks = law(laws.sticks)


@jit
def contact_targets(
    ci,
    cj,
    radius,
    gap,
    closing,
    push,
    approach,
    dt,
    dt_collision,
    skin,
    slop,
    bias,
    e0,
    e_min,
    v_star,
    target,
    impact,
    e_used,
):
    """Target closing speed of each contact for the split rule [docs/model.md §3, 4].

    * touching (gap <= skin) and closing at the (frozen) approach speed c_ref > 0:
      an impact; the target is -bounce, the rebound e c_ref that survives the push
      over the rest of the step (e from the restitution law at dv = c_ref);
    * otherwise the pair may close at most its gap within the step (gap/dt:
      speculative, never a bounce at a distance);
    * a pair overlapping by more than the slop is also driven apart at
      bias * (overlap - slop) / dt (position correction; nothing stays frozen in).
    ``approach`` is the remembered closing speed of a contact first seen at a
    distance (0 if none); ``skin`` and ``slop`` are fractions of the smaller radius.
    """
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        a = radius[i] if j < 0 else min(radius[i], radius[j])
        c_ref = max(closing[k], approach[k])
        if gap[k] <= skin * a and c_ref > 0.0 and closing[k] > 0.0:
            e = _restitution(c_ref, e0, e_min, v_star)
            t = -_bounce_speed(c_ref, push[k], e, dt, dt_collision)
            impact[k] = True
            e_used[k] = e
        else:
            t = max(gap[k], 0.0) / dt
            impact[k] = False
            e_used[k] = 0.0
        over = -gap[k] - slop * a
        if over > 0.0:
            t = min(t, -bias * over / dt)
        target[k] = t


@jit
def apply_impulses(ci, cj, nrm, pn, pt, inv_mass, U):
    """Add the velocity change of accumulated impulses (pn normal, pt friction) to U."""
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        for d in range(3):
            imp = -pn[k] * nrm[d, k] + pt[d, k]
            U[d, i] += imp * inv_mass[i]
            if j >= 0:
                U[d, j] -= imp * inv_mass[j]


@jit
def sequential_impulses(
    ci, cj, nrm, target, mu, inv_mass, U, pn, pt, max_passes, tolerance, relaxation, velocity_tolerance
):
    """Projected Gauss-Seidel passes over the contacts (sequential impulses).

    Per contact: the normal impulse accumulator pn >= 0 is moved so that the closing
    speed equals ``target`` (or stays below it with pn = 0); the friction
    accumulator pt is moved to stop the tangential slip and projected onto the cone
    |pt| <= mu pn (mu fixed for the step, so the passes converge: no stick/slip
    switch flips between passes). U (3, N) holds velocities and is updated in place;
    pn, pt are warm-start values on entry (already applied to U by the caller).
    ``relaxation`` (omega, 1 = plain Gauss-Seidel, 1 < omega < 2 over-relaxed)
    scales each correction: projected SOR, which converges markedly faster on the
    dense, wall-supported networks of a deposit. Stops when the largest change of an
    impulse in a pass is below ``tolerance`` times the largest impulse, or when the
    largest relative-velocity change a pass makes is below ``velocity_tolerance``
    (m/s; the caller sets it so that the remaining corrections move no particle
    by more than a small fraction of its radius over the step).
    Returns (passes, converged).
    """
    m = ci.size
    if m == 0:
        return 0, True
    for sweep in range(max_passes):
        largest_change = 0.0
        largest = 0.0
        largest_dv = 0.0
        for kk in range(m):
            # symmetric Gauss-Seidel: forward and backward passes alternate
            k = kk
            i = ci[k]
            j = cj[k]
            wi = inv_mass[i]
            wj = inv_mass[j] if j >= 0 else 0.0
            mr = 1.0 / (wi + wj)
            nx = nrm[0, k]
            ny = nrm[1, k]
            nz = nrm[2, k]
            rx = U[0, i]
            ry = U[1, i]
            rz = U[2, i]
            if j >= 0:
                rx -= U[0, j]
                ry -= U[1, j]
                rz -= U[2, j]
            c = rx * nx + ry * ny + rz * nz
            new_pn = max(pn[k] + relaxation * mr * (c - target[k]), 0.0)
            if new_pn == 0.0 and pn[k] == 0.0 and pt[0, k] == 0.0 and pt[1, k] == 0.0 and pt[2, k] == 0.0:
                continue  # an open contact: no normal impulse, so no friction either
            dp = new_pn - pn[k]
            pn[k] = new_pn
            rx -= dp * (wi + wj) * nx
            ry -= dp * (wi + wj) * ny
            rz -= dp * (wi + wj) * nz
            # tangential slip of j relative to i: w = -(r - (r.n) n), r = v_i - v_j
            rn = rx * nx + ry * ny + rz * nz
            qx = pt[0, k] - relaxation * mr * (rx - rn * nx)
            qy = pt[1, k] - relaxation * mr * (ry - rn * ny)
            qz = pt[2, k] - relaxation * mr * (rz - rn * nz)
            q = math.sqrt(qx * qx + qy * qy + qz * qz)
            qx, qy, qz = _cone_limit(qx, qy, qz, mu[k] * new_pn)
            dqx = qx - pt[0, k]
            dqy = qy - pt[1, k]
            dqz = qz - pt[2, k]
            pt[0, k] = qx
            pt[1, k] = qy
            pt[2, k] = qz
            U[0, i] += (dqx - dp * nx) * wi
            U[1, i] += (dqy - dp * ny) * wi
            U[2, i] += (dqz - dp * nz) * wi
            if j >= 0:
                U[0, j] -= (dqx - dp * nx) * wj
                U[1, j] -= (dqy - dp * ny) * wj
                U[2, j] -= (dqz - dp * nz) * wj
            change = max(abs(dp), math.sqrt(dqx * dqx + dqy * dqy + dqz * dqz))
            largest_change = max(largest_change, change)
            largest_dv = max(largest_dv, change * (wi + wj))
            largest = max(largest, new_pn, q)
        if largest_change <= tolerance * largest or largest == 0.0 or largest_dv <= velocity_tolerance:
            return sweep + 1, True
    return max_passes, False


@jit
def paper_impulses(
    ci, cj, nrm, gap, closing, push, mu_red, R, V, A, inv_mass, dt_collision, e0, e_min, v_star, mu_s, mu_d, J
):
    """The paper's rule taken literally [docs/model.md §3]: one pass from the start state.

    Contact when the spheres touch (gap <= 0) and approach; P = mu_red ((1+e) c +
    A delta_t); stick when |J_stick| <= mu_s P with J_stick = mu_red (w + dA_t
    delta_t), else slip with mu_d P along w. Impulses of all contacts are summed per
    particle into J (3, N), computed pair by pair from the same start state.
    Returns the number of active contacts.
    """
    active = 0
    for k in range(ci.size):
        if gap[k] > 0.0 or closing[k] <= 0.0:
            continue
        active += 1
        i = ci[k]
        j = cj[k]
        nx = nrm[0, k]
        ny = nrm[1, k]
        nz = nrm[2, k]
        e = _restitution(closing[k], e0, e_min, v_star)
        p = max(_paper_normal_impulse(closing[k], push[k], mu_red[k], e, dt_collision), 0.0)
        rx = V[0, i]
        ry = V[1, i]
        rz = V[2, i]
        ax = A[0, i]
        ay = A[1, i]
        az = A[2, i]
        if j >= 0:
            rx -= V[0, j]
            ry -= V[1, j]
            rz -= V[2, j]
            ax -= A[0, j]
            ay -= A[1, j]
            az -= A[2, j]
        rn = rx * nx + ry * ny + rz * nz
        an = ax * nx + ay * ny + az * nz
        # stick impulse on i: mu_red (w + (A_j - A_i)_t delta_t), w = -(r - rn n)
        sx = -mu_red[k] * ((rx - rn * nx) + (ax - an * nx) * dt_collision)
        sy = -mu_red[k] * ((ry - rn * ny) + (ay - an * ny) * dt_collision)
        sz = -mu_red[k] * ((rz - rn * nz) + (az - an * nz) * dt_collision)
        s = math.sqrt(sx * sx + sy * sy + sz * sz)
        if s > mu_s * p and s > 0.0:
            f = mu_d * p / s
            sx *= f
            sy *= f
            sz *= f
        jx = -p * nx + sx
        jy = -p * ny + sy
        jz = -p * nz + sz
        J[0, i] += jx
        J[1, i] += jy
        J[2, i] += jz
        if j >= 0:
            J[0, j] -= jx
            J[1, j] -= jy
            J[2, j] -= jz
    return active
