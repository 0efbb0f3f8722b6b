"""Sub-step kernels of the soft contact model [docs/model.md §10].

:func:`contact_forces` evaluates the soft pair contacts over a Verlet neighbour list and
the soft wall contacts, :func:`contact_energy` what their springs store; the sub-step loop
that calls them is ``kernels.substeps``.

Contact law: ``laws.soft`` (normal spring-dashpot clipped at zero, damping from the
restitution law at the approach speed, frozen per contact; Cundall-Strack friction).
Contact histories live in per-contact arrays that the kernel updates in place:
``active`` (1 while the spheres overlap), ``damping`` (c_n, N s/m), ``xi`` (3, M)
tangential spring displacement (m), ``sliding`` (1 while sliding). Wall contacts keep
the same per particle.

Shapes: R, V, F (3, N); per-particle arrays (N,); pair arrays (M,).
Units: SI. ``stats`` (4,): [contact work (J), largest pair overlap (fraction of the
smaller radius), largest wall penetration (fraction of the radius), sub-steps done].
"""

from __future__ import annotations

import math

from ..laws import contact as contact_laws
from ..laws import soft as laws
from ..laws import wall as wall_laws
from .jit import jit, law

_restitution = law(contact_laws.restitution)
_normal_force = law(laws.normal_force)
_coulomb = law(laws.coulomb)
_penetration = law(wall_laws.penetration)


@jit
def _begin(closing, m_eff, stiffness, e0, e_min, v_star, zeta_table, e_low, e_high):
    """c_n of a contact that begins with normal approach speed ``closing``: e from the
    restitution law, zeta from ``zeta_table`` (``laws.soft.damping_ratio`` sampled
    uniformly over the law's range [e_low, e_high], interpolated linearly: a bisection
    per new contact made the hot loop 1.5x slower)."""
    e = _restitution(max(closing, 0.0), e0, e_min, v_star)
    n = zeta_table.size
    if n == 1 or e_high <= e_low:
        zeta = zeta_table[0]
    else:
        u = (min(max(e, e_low), e_high) - e_low) / (e_high - e_low) * (n - 1)
        k = min(int(u), n - 2)
        f = u - k
        zeta = zeta_table[k] * (1.0 - f) + zeta_table[k + 1] * f
    return 2.0 * zeta * math.sqrt(stiffness * m_eff)


@jit
def _start_weight(overlap, closing, h):
    """tau - h/2: how much longer than the Verlet kick's h/2 a contact that began within
    the sub-step has acted (tau = overlap / closing, at most h)."""
    tau = overlap / closing if closing > 0.0 else h
    return min(tau, h) - 0.5 * h


@jit
def _tangential_force(x0, x1, x2, vtx, vty, vtz, nx, ny, nz, h, normal, k_t, damping_t, sliding, mu_s, mu_d):
    """Cundall-Strack: turn xi = (x0, x1, x2) into the tangent plane (keeping its length),
    add v_t h, trial force -k_t xi - c_t v_t, Coulomb limit (mu_s sticking, mu_d sliding);
    a sliding contact's xi is cut back to match. Returns (force on i (3), new xi (3),
    sliding). Scalars only: the kernel's loop keeps everything in registers."""
    old = x0 * x0 + x1 * x1 + x2 * x2
    if old > 0.0:
        xn = x0 * nx + x1 * ny + x2 * nz
        x0 -= xn * nx
        x1 -= xn * ny
        x2 -= xn * nz
        new = x0 * x0 + x1 * x1 + x2 * x2
        if new > 0.0:
            s = math.sqrt(old / new)
            x0 *= s
            x1 *= s
            x2 *= s
    x0 += vtx * h
    x1 += vty * h
    x2 += vtz * h
    fx = -k_t * x0 - damping_t * vtx
    fy = -k_t * x1 - damping_t * vty
    fz = -k_t * x2 - damping_t * vtz
    mu = mu_d if sliding == 1 else mu_s
    f2 = fx * fx + fy * fy + fz * fz
    limit = mu * normal
    if f2 > limit * limit:
        fx, fy, fz, _ = _coulomb(fx, fy, fz, normal, mu_d)
        return (
            fx,
            fy,
            fz,
            -(fx + damping_t * vtx) / k_t,
            -(fy + damping_t * vty) / k_t,
            -(fz + damping_t * vtz) / k_t,
            1,
        )
    return fx, fy, fz, x0, x1, x2, 0


@jit
def contact_forces(
    R,
    V,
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
):
    """Fc = the soft contact forces (3, N) at positions R and velocities V (the end-of-step
    velocities predicted by the caller, so that the dashpot is not a half step late);
    updates the histories (xi advanced by h).

    A contact that begins within the sub-step has acted only for tau = delta / c of it
    (c its closing speed), while the Verlet kicks count its first force for h/2: the
    difference, F (tau - h/2), is recorded as an impulse for the caller to apply: particle
    ``start_i[e]`` gets ``start_J[:, e]`` (events are rare, so a short list, not an array
    per particle). Without it the damping force, which jumps at the first touch, makes the
    restitution's error first order in h and dependent on the arrival phase.
    Returns the number of start events.
    """
    events = 0
    n = radius.size
    for i in range(n):
        Fc[0, i] = 0.0
        Fc[1, i] = 0.0
        Fc[2, i] = 0.0
    for k in range(pi.size):
        i = pi[k]
        j = pj[k]
        dx = R[0, j] - R[0, i]
        dy = R[1, j] - R[1, i]
        dz = R[2, j] - R[2, i]
        d2 = dx * dx + dy * dy + dz * dz
        reach = radius[i] + radius[j]
        if d2 >= reach * reach:
            p_active[k] = 0
            continue
        d = math.sqrt(d2)
        overlap = reach - d
        nx = dx / d
        ny = dy / d
        nz = dz / d
        rx = V[0, i] - V[0, j]
        ry = V[1, i] - V[1, j]
        rz = V[2, i] - V[2, j]
        closing = rx * nx + ry * ny + rz * nz
        m_eff = mass[i] * mass[j] / (mass[i] + mass[j])
        begins = p_active[k] == 0
        if begins:
            p_active[k] = 1
            p_damping[k] = _begin(closing, m_eff, k_n, e0, e_min, v_star, zeta_table, e_low, e_high)
            p_xi[0, k] = 0.0
            p_xi[1, k] = 0.0
            p_xi[2, k] = 0.0
            p_sliding[k] = 0
        fn = _normal_force(overlap, closing, k_n, p_damping[k])
        ft0, ft1, ft2, p_xi[0, k], p_xi[1, k], p_xi[2, k], p_sliding[k] = _tangential_force(
            p_xi[0, k],
            p_xi[1, k],
            p_xi[2, k],
            rx - closing * nx,
            ry - closing * ny,
            rz - closing * nz,
            nx,
            ny,
            nz,
            h,
            fn,
            k_t,
            tangential_damping * p_damping[k],
            p_sliding[k],
            mu_s,
            mu_d,
        )
        fx = -fn * nx + ft0
        fy = -fn * ny + ft1
        fz = -fn * nz + ft2
        Fc[0, i] += fx
        Fc[1, i] += fy
        Fc[2, i] += fz
        Fc[0, j] -= fx
        Fc[1, j] -= fy
        Fc[2, j] -= fz
        if begins:
            late = _start_weight(overlap, closing, h)
            if events + 2 <= start_i.size:
                start_i[events] = i
                start_J[0, events] = late * fx
                start_J[1, events] = late * fy
                start_J[2, events] = late * fz
                start_i[events + 1] = j
                start_J[0, events + 1] = -late * fx
                start_J[1, events + 1] = -late * fy
                start_J[2, events + 1] = -late * fz
                events += 2
        stats[1] = max(stats[1], overlap / min(radius[i], radius[j]))
    if wall_on:
        nx = -facing
        for i in range(n):
            depth = _penetration(R[0, i], radius[i], wall_x, facing)
            if depth <= 0.0:
                w_active[i] = 0
                continue
            closing = V[0, i] * nx
            begins = w_active[i] == 0
            if begins:
                w_active[i] = 1
                w_damping[i] = _begin(
                    closing, mass[i], k_n_wall, e0, e_min, v_star, zeta_table, e_low, e_high
                )
                w_xi[0, i] = 0.0
                w_xi[1, i] = 0.0
                w_xi[2, i] = 0.0
                w_sliding[i] = 0
            fn = _normal_force(depth, closing, k_n_wall, w_damping[i])
            ft0, ft1, ft2, w_xi[0, i], w_xi[1, i], w_xi[2, i], w_sliding[i] = _tangential_force(
                w_xi[0, i],
                w_xi[1, i],
                w_xi[2, i],
                V[0, i] - closing * nx,
                V[1, i],
                V[2, i],
                nx,
                0.0,
                0.0,
                h,
                fn,
                k_t_wall,
                tangential_damping * w_damping[i],
                w_sliding[i],
                mu_s,
                mu_d,
            )
            fx = -fn * nx + ft0
            Fc[0, i] += fx
            Fc[1, i] += ft1
            Fc[2, i] += ft2
            if begins:
                late = _start_weight(depth, closing, h)
                if events < start_i.size:
                    start_i[events] = i
                    start_J[0, events] = late * fx
                    start_J[1, events] = late * ft1
                    start_J[2, events] = late * ft2
                    events += 1
            stats[2] = max(stats[2], depth / radius[i])
    return events


@jit
def contact_energy(
    R, radius, pi, pj, p_active, p_xi, wall_on, wall_x, facing, w_active, w_xi, k_n, k_t, k_n_wall, k_t_wall
):
    """Elastic energy (J) stored in the contacts' normal and tangential springs."""
    total = 0.0
    for k in range(pi.size):
        if p_active[k] == 0:
            continue
        i = pi[k]
        j = pj[k]
        d = math.sqrt((R[0, j] - R[0, i]) ** 2 + (R[1, j] - R[1, i]) ** 2 + (R[2, j] - R[2, i]) ** 2)
        overlap = radius[i] + radius[j] - d
        if overlap > 0.0:
            total += 0.5 * k_n * overlap * overlap
        total += 0.5 * k_t * (p_xi[0, k] ** 2 + p_xi[1, k] ** 2 + p_xi[2, k] ** 2)
    if wall_on:
        for i in range(radius.size):
            if w_active[i] == 0:
                continue
            depth = _penetration(R[0, i], radius[i], wall_x, facing)
            if depth > 0.0:
                total += 0.5 * k_n_wall * depth * depth
            total += 0.5 * k_t_wall * (w_xi[0, i] ** 2 + w_xi[1, i] ** 2 + w_xi[2, i] ** 2)
    return total
