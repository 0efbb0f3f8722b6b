"""Each preset's own quantities, from the run's traces, against the closed forms.

``scene.analysis`` names the analysis: ``sliding`` (8.1), ``spring-pair`` (8.2),
``gyration`` (8.3), ``head-on`` (8.4), ``impact`` (a wall impact, docs/model.md §3
failure 2). Errors are relative unless named otherwise.
"""

from __future__ import annotations

import math

import numpy as np

from . import exact


def stop_time(t: np.ndarray, v_along: np.ndarray, v0: float) -> float | None:
    """First time the speed along the initial direction reaches zero (s), or None.

    ``v_along`` is the velocity projected on its direction at ``t[0]`` (speed ``v0``).
    A friction stop (a stick) sets the velocity to exactly zero at the end of a step, so
    the stop lies inside the step before the first stopped sample: it is extrapolated
    from the last two sliding samples (exact for a constant deceleration, docs/model.md §8.1,
    second-order for the curved u(t) of 8.2), clamped between the last sliding and the
    first stopped sample. Where the velocity changes sign instead (friction flips with the
    motion, or a stuck spring pair's first sample creeps back at 1e-9..1e-5 v0) the same
    extrapolation is used: the deceleration jumps at the stop, and interpolating across
    the jump is first-order biased (up to +6 % on 8.2, against 5e-4 extrapolated). With
    fewer than two sliding samples, or a speed that was not decreasing, a sign change is
    interpolated linearly between the samples either side.

    Threshold: stopped means ``v_along <= 1e-9 |v0|``. Since the sign of a sample, not
    the threshold, picks extrapolation or interpolation, the threshold only has to catch
    round-off: the stick gives exactly zero, and the projection (or a spring pair's
    half-difference) of a stuck velocity leaves round-off of either sign (up to 9e-19 |v0|
    measured on the verification runs, so a zero threshold would miss a stop), far below
    1e-9 |v0|, while a sliding sample that slow lies within about 1e-9 T of the stop T
    anyway (any threshold from 1e-12 to 1e-6 gives the same stops on those runs). The
    solver's former 1e-6 mattered only because it made that choice (a stuck pair
    creeping back faster than 1e-6 v0 was interpolated across the stop).
    """
    t = np.asarray(t, float)
    v_along = np.asarray(v_along, float)
    tiny = 1e-9 * max(abs(v0), 1e-300)
    hit = np.nonzero(v_along <= tiny)[0]
    if hit.size == 0:
        return None
    k = int(hit[0])
    if k == 0:
        return float(t[0])
    if k >= 2:
        t1, t2, s1, s2 = t[k - 2], t[k - 1], v_along[k - 2], v_along[k - 1]
        if s1 > s2 > 0.0:
            # from the sliding side: the deceleration jumps at the stop (friction turns
            # static or flips with the motion), so interpolating across it is biased
            return float(min(max(t2 + s2 * (t2 - t1) / (s1 - s2), t2), t[k]))
    if v_along[k] < -tiny:
        return float(t[k - 1] + v_along[k - 1] * (t[k] - t[k - 1]) / (v_along[k - 1] - v_along[k]))
    return float(t[k])


def _mass(scene, pid: int) -> float:
    """Mass (kg) of scene particle ``pid`` (from the scene: it may have been removed)."""
    p = scene.particles
    a = p.radii[pid] if p.radii else p.radius
    return p.density * 4.0 / 3.0 * math.pi * a**3


def _normal_force(scene) -> float:
    E = scene.field.E if scene.field is not None else (0.0, 0.0, 0.0)
    return -scene.wall.facing * scene.particles.charge * E[0]


def _sliding(result) -> dict:
    scene = result.scene
    tr = result.traces.get(0)
    if tr is None or len(tr) < 2:
        return {}
    t = tr[:, 0]
    tangential = tr[:, 2:4] - tr[0, 2:4]
    s = np.hypot(tangential[:, 0], tangential[:, 1])
    v_start = tr[0, 5:7]
    v0 = float(np.hypot(*v_start))
    v_along = tr[:, 5:7] @ (v_start / max(v0, 1e-300))
    mass = _mass(scene, 0)
    ref = exact.sliding(v0, mass, _normal_force(scene), scene.contact.friction_dynamic)
    stop = stop_time(t, v_along, v0)
    s_exact = exact.sliding_distance(t, v0, mass, _normal_force(scene), scene.contact.friction_dynamic)
    return {
        "v0": v0,
        "distance": float(s[-1]),
        "distance_exact": ref["distance"],
        "distance_error": float(s[-1] / ref["distance"] - 1.0),
        "stop_time": stop,
        "stop_time_exact": ref["stop_time"],
        "stop_time_error": None if stop is None else float(stop / ref["stop_time"] - 1.0),
        "s_t_max_error": float(np.max(np.abs(s - s_exact)) / ref["distance"]),
        "max_wall_gap": float(np.max(np.abs(tr[:, 1] - tr[0, 1]))),
    }


def _spring_pair(result) -> dict:
    scene = result.scene
    a, b = result.traces.get(0), result.traces.get(1)
    if a is None or b is None or len(a) < 2:
        return {}
    t = a[:, 0]
    sep = np.linalg.norm(b[:, 1:4] - a[:, 1:4], axis=1)
    rest = float(sep[0]) if scene.spring.rest_length is None else scene.spring.rest_length
    u = 0.5 * (sep - rest)
    rel_velocity = 0.5 * (b[:, 4:7] - a[:, 4:7])
    v0 = float(np.linalg.norm(rel_velocity[0]))
    v_along = rel_velocity @ (rel_velocity[0] / max(v0, 1e-300))
    mass = _mass(scene, 0)
    ref = exact.spring_pair(
        v0,
        mass,
        scene.spring.stiffness,
        _normal_force(scene),
        scene.contact.friction_dynamic,
        scene.contact.friction_static,
    )
    stop = stop_time(t, v_along, v0)
    before = t <= min(stop if stop is not None else t[-1], ref["stop_time"])
    u_exact = exact.spring_pair_u(
        t[before], v0, mass, scene.spring.stiffness, _normal_force(scene), scene.contact.friction_dynamic
    )
    u_max = float(u.max())
    # coming back means sliding back, not the creep of a stuck contact (~1e-6 of u_max)
    came_back = bool(stop is not None and u[-1] < u_max - 1e-3 * max(abs(u_max), 1e-12))
    return {
        "v0": v0,
        "u_max": u_max,
        "u_max_exact": ref["u_max"],
        "u_max_error": float(u_max / ref["u_max"] - 1.0),
        "stop_time": stop,
        "stop_time_exact": ref["stop_time"],
        "stop_time_error": None if stop is None else float(stop / ref["stop_time"] - 1.0),
        "u_t_max_error": float(np.max(np.abs(u[before] - u_exact)) / ref["u_max"]),
        "comes_back_exact": ref["comes_back"],
        "came_back": came_back,
    }


def _gyration(result) -> dict:
    scene = result.scene
    tr = result.traces.get(0)
    if tr is None or len(tr) < 2:
        return {}
    t = tr[:, 0]
    q = scene.particles.charge
    mass = _mass(scene, 0)
    E = scene.field.E if scene.field is not None else (0.0, 0.0, 0.0)
    B = scene.field.B if scene.field is not None else (0.0, 0.0, 0.0)
    r_ex, v_ex = exact.gyration(t, tr[0, 1:4], tr[0, 4:7], q, mass, E, B)
    err = np.linalg.norm(tr[:, 1:4] - r_ex, axis=1)
    extent = float(np.max(np.linalg.norm(r_ex - r_ex[0], axis=1)))
    out = {
        "position_error_max": float(err.max()),
        "position_error_relative": float(err.max() / max(extent, 1e-300)),
        "final_position_error_relative": float(err[-1] / max(extent, 1e-300)),
        "velocity_error_relative": float(
            np.max(np.linalg.norm(tr[:, 4:7] - v_ex, axis=1))
            / max(float(np.linalg.norm(v_ex, axis=1).max()), 1e-300)
        ),
    }
    bn = float(np.linalg.norm(B))
    if bn > 0.0:
        b = np.asarray(B) / bn
        v_d = np.cross(E, B) / bn**2
        w = tr[:, 4:7] - v_d
        perp = w - (w @ b)[:, None] * b
        norm = np.linalg.norm(perp, axis=1)
        out["v_perp_relative_change"] = float(np.max(np.abs(norm / norm[0] - 1.0)))
        dt_max = float(result.dt_series.max()) if result.dt_series.size else 0.0
        out["omega_dt_max"] = abs(q) * bn / mass * dt_max
    return out


def _head_on(result) -> dict:
    scene = result.scene
    a, b = result.traces.get(0), result.traces.get(1)
    if a is None or b is None or len(a) < 2:
        return {}
    n = a[0, 1:4] - b[0, 1:4]
    n = -n / np.linalg.norm(n)  # from 0 to 1
    mi, mj = _mass(scene, 0), _mass(scene, 1)
    ui, uj = float(a[0, 4:7] @ n), float(b[0, 4:7] @ n)
    c = scene.contact
    e = (
        exact.restitution(ui - uj, c.restitution, c.restitution_min, c.v_star)
        if c.law == "velocity"
        else c.restitution
    )
    ref = exact.head_on(mi, mj, ui, uj, e)
    ui2, uj2 = float(a[-1, 4:7] @ n), float(b[-1, 4:7] @ n)
    p0 = mi * a[0, 4:7] + mj * b[0, 4:7]
    p1 = mi * a[-1, 4:7] + mj * b[-1, 4:7]
    ke0 = 0.5 * (mi * a[0, 4:7] @ a[0, 4:7] + mj * b[0, 4:7] @ b[0, 4:7])
    ke1 = 0.5 * (mi * a[-1, 4:7] @ a[-1, 4:7] + mj * b[-1, 4:7] @ b[-1, 4:7])
    scale = max(abs(ui - uj), 1e-300)
    return {
        "restitution": e,
        "u_i": ui2,
        "u_j": uj2,
        "u_i_exact": ref["u_i"],
        "u_j_exact": ref["u_j"],
        "velocity_error": max(abs(ui2 - ref["u_i"]), abs(uj2 - ref["u_j"])) / scale,
        "momentum_error": float(np.linalg.norm(p1 - p0) / max(np.linalg.norm(p0), mi * scale)),
        "energy_loss": float(ke0 - ke1),
        "energy_loss_exact": ref["energy_loss"],
        "energy_loss_error": float((ke0 - ke1) - ref["energy_loss"]) / max(ke0, 1e-300),
        "collided": bool(abs(ui2 - ui) > 1e-9 * scale),
    }


def _impact(result) -> dict:
    scene = result.scene
    tr = result.traces.get(0)
    if tr is None or len(tr) < 2:
        return {}
    a = scene.particles.radii[0] if scene.particles.radii else scene.particles.radius
    facing = scene.wall.facing
    gap = (scene.wall.x - tr[:, 1] - a) if facing < 0 else (tr[:, 1] - a - scene.wall.x)
    normal_speed = -facing * tr[:, 4]  # positive towards the wall
    c0 = float(normal_speed[0])
    k_turn = int(np.argmax(normal_speed < 0.0)) if np.any(normal_speed < 0.0) else None
    out = {"impact_speed": c0, "max_penetration": float(max(-gap.min(), 0.0) / a)}
    if k_turn is None:
        out["rebounded"] = False
        return out
    c = scene.contact
    e = (
        exact.restitution(c0, c.restitution, c.restitution_min, c.v_star)
        if c.law == "velocity"
        else c.restitution
    )
    leave = float(-normal_speed[-1])
    out.update(
        {
            "rebounded": True,
            "restitution": e,
            "rebound_speed": leave,
            "rebound_ratio_error": float(leave / (e * c0) - 1.0) if e * c0 > 0 else math.nan,
            "turning_gap": float(gap[max(k_turn - 1, 0)]) / a,
            "tunnelled": bool(np.any(gap < -2.0 * a)),
        }
    )
    return out


_ANALYSES = {
    "sliding": _sliding,
    "spring-pair": _spring_pair,
    "gyration": _gyration,
    "head-on": _head_on,
    "impact": _impact,
}


def analyse(result) -> dict:
    """The scene's own quantities (empty for ``analysis = "none"``)."""
    fn = _ANALYSES.get(result.scene.analysis)
    return fn(result) if fn is not None else {}
