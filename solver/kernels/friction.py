"""Friction state of the split contact rule [docs/model.md §3 failures 1 and 3], as kernels.

A contact's friction coefficient is fixed for the step (so the Gauss-Seidel passes
converge): mu_s for a contact that stuck in the previous step, mu_d for one that was
sliding ("kinetic until it stops"); a new contact gets the verdict of an isolated stick
test (``laws.contact.sticks``), and a new contact that is no impact but already slips
faster than the slop per step slides. At the end of the step the contact's new state
is read off its impulses: sliding when the friction impulse is on its cone, stuck
otherwise, and a slide whose slip reverses within the step passed through rest: it
stopped, and static friction decides the next step.

Conventions as ``kernels.impulses``; per-contact arrays (M,), state arrays (3, N);
``state`` codes: 1 sliding, 0 stuck, -1 unloaded or unknown.
"""

from __future__ import annotations

import math

from ..laws import contact as laws
from .jit import jit, law

_sticks = law(laws.sticks)


@jit
def _relative(V, i, j):
    """v_i - v_j (the wall: at rest)."""
    if j >= 0:
        return V[0, i] - V[0, j], V[1, i] - V[1, j], V[2, i] - V[2, j]
    return V[0, i], V[1, i], V[2, i]


@jit
def _tangential(rx, ry, rz, nx, ny, nz):
    rn = rx * nx + ry * ny + rz * nz
    return rx - rn * nx, ry - rn * ny, rz - rn * nz


@jit
def friction_coefficients(
    ci,
    cj,
    nrm,
    V,
    A,
    mu_red,
    target,
    closing,
    push,
    impact,
    remembered,
    radius,
    dt,
    slop,
    mu_s,
    mu_d,
    out_mu,
    out_state,
):
    """Friction coefficient of each contact for this step and its state at the start.

    ``remembered``: the state the memory holds for the contact (-1: new). A new contact:
    stick test |J_stick| <= mu_s P with the estimates J_stick = mu_red |w + A_t dt| and
    P = mu_red (max(c - target, 0) + max(A dt, 0)); a new non-impact slipping faster than
    ``slop`` radii per step slides.
    """
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        was = remembered[k]
        if was >= 0:
            out_mu[k] = mu_d if was == 1 else mu_s
            out_state[k] = was
            continue
        rx, ry, rz = _relative(V, i, j)
        ax = A[0, i]
        ay = A[1, i]
        az = A[2, i]
        if j >= 0:
            ax -= A[0, j]
            ay -= A[1, j]
            az -= A[2, j]
        nx = nrm[0, k]
        ny = nrm[1, k]
        nz = nrm[2, k]
        wx, wy, wz = _tangential(rx, ry, rz, nx, ny, nz)
        bx, by, bz = _tangential(ax, ay, az, nx, ny, nz)
        sx = wx + bx * dt
        sy = wy + by * dt
        sz = wz + bz * dt
        stick = mu_red[k] * math.sqrt(sx * sx + sy * sy + sz * sz)
        normal = mu_red[k] * (max(closing[k] - target[k], 0.0) + max(push[k] * dt, 0.0))
        a = radius[i] if j < 0 else min(radius[i], radius[j])
        slipping = (not impact[k]) and math.sqrt(wx * wx + wy * wy + wz * wz) > slop * a / dt
        if _sticks(stick, normal, mu_s) and not slipping:
            out_mu[k] = mu_s
            out_state[k] = 0
        else:
            out_mu[k] = mu_d
            out_state[k] = 1


@jit
def stop_fractions(ci, cj, nrm, V_start, V_end, pn_total, mu, start_state, mu_s, out_fraction):
    """Where a kinetic slide stops within the step: the fraction s of the step at which
    its slip w(t), linear from w(0) to w(dt), passes through zero (constant forces:
    exact), for contacts that slid at the start (``start_state`` 1, mu < mu_s), carry a
    normal impulse and whose slip reverses within the step; -1 elsewhere. Returns the
    number of such contacts. s = |w0|^2 / (|w0|^2 - w0 . w1)."""
    count = 0
    for k in range(ci.size):
        out_fraction[k] = -1.0
        if start_state[k] != 1 or mu[k] >= mu_s or pn_total[k] <= 0.0:
            continue
        i = ci[k]
        j = cj[k]
        nx = nrm[0, k]
        ny = nrm[1, k]
        nz = nrm[2, k]
        rx, ry, rz = _relative(V_start, i, j)
        w0x, w0y, w0z = _tangential(rx, ry, rz, nx, ny, nz)
        rx, ry, rz = _relative(V_end, i, j)
        w1x, w1y, w1z = _tangential(rx, ry, rz, nx, ny, nz)
        dot = w0x * w1x + w0y * w1y + w0z * w1z
        if dot < 0.0:
            w0sq = w0x * w0x + w0y * w0y + w0z * w0z
            out_fraction[k] = w0sq / (w0sq - dot)
            count += 1
    return count


@jit
def friction_update(
    ci,
    cj,
    nrm,
    V_start,
    V_plus,
    V_end,
    pn_total,
    pt_total,
    mu,
    start_state,
    located,
    gap,
    closing,
    approach,
    impact,
    radius,
    skin,
    t,
    dt,
    prev_start,
    prev_steps,
    prev_distance,
    out_state,
    out_approach,
    out_slide_start,
    out_slide_steps,
    out_slide_distance,
    out_stopped,
):
    """The contact's state after the step, what it remembers, and the stops.

    * state: -1 unloaded (no normal impulse); 1 sliding when |pt| reached mu pn (to a
      relative 1e-6) and the slip did not reverse within the step; 0 stuck otherwise;
    * approach: the closing speed of a contact still apart (the largest seen, frozen for
      the impact's restitution), 0 after an impact or once touching;
    * slide_start / slide_steps / slide_distance: when the current slide began, how many
      steps it has lasted and how far it has slipped (m, the trapezoidal sum of the slip
      speed after the impulsive phase, ``V_plus``, to the end of the step: an impact's
      friction acts at once and slips nothing); ``out_stopped[k]`` when a slide (state 1
      at the start) ended stuck.
    ``pn_total``, ``pt_total``: the step's normal (M,) and friction (3, M) impulses.
    ``located``: contacts whose stop was located within the step and re-solved with the
    static test there (:func:`stop_fractions`): they stopped; on the cone they broke
    loose again and slide back (a new slide from this step), inside it they stuck.
    """
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        total_n = pn_total[k]
        total_t = math.sqrt(pt_total[0, k] ** 2 + pt_total[1, k] ** 2 + pt_total[2, k] ** 2)
        nx = nrm[0, k]
        ny = nrm[1, k]
        nz = nrm[2, k]
        rx, ry, rz = _relative(V_start, i, j)
        w0x, w0y, w0z = _tangential(rx, ry, rz, nx, ny, nz)
        rx, ry, rz = _relative(V_end, i, j)
        w1x, w1y, w1z = _tangential(rx, ry, rz, nx, ny, nz)
        reversed_slip = w0x * w1x + w0y * w1y + w0z * w1z < 0.0
        if total_n > 0.0:
            on_cone = total_t >= mu[k] * total_n * (1.0 - 1e-6) and total_t > 0.0
            if located[k]:
                state = 1 if on_cone else 0
            else:
                state = 1 if (on_cone and not reversed_slip) else 0
        else:
            state = -1
        out_state[k] = state
        a = radius[i] if j < 0 else min(radius[i], radius[j])
        if impact[k]:
            out_approach[k] = 0.0
        elif gap[k] > skin * a and closing[k] > 0.0:
            out_approach[k] = max(approach[k], closing[k])
        else:
            out_approach[k] = 0.0
        continuing = start_state[k] == 1 and not located[k]
        out_slide_start[k] = prev_start[k] if continuing else t
        rx, ry, rz = _relative(V_plus, i, j)
        wpx, wpy, wpz = _tangential(rx, ry, rz, nx, ny, nz)
        slipped = (
            0.5
            * (math.sqrt(wpx * wpx + wpy * wpy + wpz * wpz) + math.sqrt(w1x * w1x + w1y * w1y + w1z * w1z))
            * dt
        )
        out_slide_distance[k] = (prev_distance[k] if continuing else 0.0) + slipped
        if state == 1:
            out_slide_steps[k] = prev_steps[k] + 1 if continuing else 1
        else:
            out_slide_steps[k] = 0
        out_stopped[k] = located[k] or (continuing and state == 0)


@jit
def stop_steps(distance, radius, long_steps, order, tolerance):
    """Steps a friction stop of ``distance`` (m) needs: ``long_steps`` (the relative
    accuracy of the coarse-step warning: 20 steps for order 2, 400 for order 1), or fewer
    for a short slide, whose distance error (about distance / N^order) is within
    ``tolerance`` radii already with N = (distance / (tolerance a))^(1/order) steps."""
    if distance <= 0.0:
        return 1.0
    short = (distance / (tolerance * radius)) ** (1.0 / order)
    return max(1.0, min(float(long_steps), math.ceil(short)))


@jit
def step_limit_measures(
    ci,
    cj,
    nrm,
    V,
    closing,
    pn_total,
    mu,
    state_start,
    mu_red,
    radius,
    dt,
    slid,
    elapsed,
    long_steps,
    order,
    tolerance,
):
    """(largest closing rate c/a (1/s) of the closing contacts, the largest step (s) that
    resolves every slide's stop by the steps it needs) for the impulse model's physical
    step limits [docs/model.md §10]. A sliding contact with slip speed w and load-bearing normal
    impulse P over dt (``pn_total``: the load phase's; an impact's impulse acts at once, not
    over the slide) decelerates at mu P / (mu_red dt): it stops after T = w mu_red dt /
    (mu P), having slid w T / 2 more than the ``slid`` (m) so far. A slide is judged by its
    whole length and duration (``elapsed`` s so far plus T), not by what is left of it
    (else the steps shrink without end near the stop), with :func:`stop_steps`."""
    rate = 0.0
    limit = math.inf
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        a = radius[i] if j < 0 else min(radius[i], radius[j])
        if closing[k] > 0.0:
            rate = max(rate, closing[k] / a)
        if state_start[k] != 1 or pn_total[k] <= 0.0 or mu[k] <= 0.0:
            continue
        rx, ry, rz = _relative(V, i, j)
        wx, wy, wz = _tangential(rx, ry, rz, nrm[0, k], nrm[1, k], nrm[2, k])
        w = math.sqrt(wx * wx + wy * wy + wz * wz)
        T = w * mu_red[k] * dt / (mu[k] * pn_total[k])
        steps = stop_steps(slid[k] + 0.5 * w * T, a, long_steps, order, tolerance)
        if steps > 1.0:
            limit = min(limit, (elapsed[k] + T) / steps)
    return rate, limit
