"""Soft contacts against a second code, LIGGGHTS 3.8 (docs/model.md 10; issue 9 item 6).

REBOUND has no friction and no soft wall; LIGGGHTS (Debian package ``liggghts``) has both.
The reference scene is run *without the near field* (LIGGGHTS has no such pair law) by both
codes from the same RSA packing (``solver.state.initial_state`` of each seed), with the
same masses, radii, field force (q E where x >= 5, ``fix addforce`` in a region), wall
(``fix wall/gran`` plane x = 6), rotation frozen (``fix nve``) and linear spring-dashpot:
k_n from ``contact.max_overlap`` = 0.1 at ``contact.approach_speed`` = 50 m/s, k_t = 2/7
k_n, c_n = 2 zeta sqrt(k_n m_eff) for pairs (m_eff = m/2) and the wall (m_eff = m), the
normal force clipped at zero in both (LIGGGHTS: ``limitForce on``).

Choices, and why:

* constant restitution (``contact.law = "constant"``, e = 0.5 and 0.2): our damping is per
  contact from the law at its approach speed, LIGGGHTS's per material pair, so both use one
  damping ratio zeta, the clipped model's (``solver.laws.soft.damping_ratio``);
* LIGGGHTS ``hooke`` with the Young's moduli that give k_n for pairs and the wall and the
  coefficientRestitution e' that its *unclipped* formula maps to the same c_n (e = 0.5:
  e' = 0.4363), ``ktToKnUser on`` for k_t = 2/7 k_n; for e = 0.2 e' would be 0.0345, below
  the 0.05 that LIGGGHTS refuses, so ``hooke/stiffness`` with ``absolute_damping`` takes
  the same k_n, k_t, c_n directly (``verify/liggghts_bench.py``);
* one friction coefficient (LIGGGHTS has one): mu_s = mu_d = 0.2;
* c_t = 0 in both (``contact.tangential_damping = 0``, ``tangential_damping off``):
  LIGGGHTS's tangential dashpot is not held to the Coulomb limit (it acts unlimited while
  the spring part is within it, e.g. in every contact's first step), ours is; with c_t = c_n
  the deposits differ by a third in mean d for that reason (the sliding rows show it on
  one sphere), with c_t = 0 the two tangential laws are the same;
* LIGGGHTS at a fixed step, half our sub-step at the start (ours: t_c ``substep_fraction``,
  capped so that the fastest particle moves 2.5 % of the neighbour skin per sub-step, i.e.
  5e-6 s = t_c/63 while the particles arrive): LIGGGHTS's error in e is first order, 2 % at
  our step for e = 0.2 (ours 0.1 %), enough to move the deposited fraction at 0.1 s by a
  combined standard error; at half the step it is 1 %.

Rows:

* binary impacts, the first thing to get right: a head-on pair and a wall impact at 10 m/s,
  e of both codes at t_c/40 (the setting's sub-step) and t_c/160 against the law's e
  (LIGGGHTS averaged over arrival phases: its error is first order in the step and depends
  on the phase; the spread is in the row's notes), and the observed order of each code's
  error in e between the two steps: 2 for ours (start-of-contact correction), 1 for
  LIGGGHTS;
* sliding on the wall (docs/model.md 8.1) with c_t = 0 in both codes, within 0.5 %;
* the ensembles (8 seeds): for the remaining and the deposited particles, the deposition
  fraction (d <= d_tar), the layer thickness x_wall - mean x, std x, mean d and std d; the
  ensemble means of the two codes must agree within two combined standard errors, or the
  absolute floors 0.01 (fractions) and 0.002 m (lengths) [docs/model.md 10]. One row per
  restitution: the worst figure's score (|difference| / allowed), <= 1.

Quick (CI): 200 particles in a droplet of radius 0.6 m (the reference scene's packing
fraction), 0.1 s; full: the reference scene (1000 particles, 1 s). Where ``liggghts`` is
not installed the case is skipped with its reason (one row, verdict "skipped").
"""

from __future__ import annotations

import math
import time

import numpy as np

import solver
from solver.contacts.soft import reference_stiffness
from solver.fom import deposited_mask, figures_of_merit
from solver.laws import soft as soft_laws
from solver.state import initial_state

from .. import liggghts_bench as lg
from ..common import CaseResult, observed_order, row, scene

SECTION = "10"
RESTITUTIONS = (0.5, 0.2)
FRICTION = 0.2
SEEDS = tuple(range(1, 9))
#: the figures compared, per population; floors: fractions 0.01, lengths 0.002 m [docs/model.md 10]
FIGURES = {"deposition_fraction": 0.01, "x_from_wall": 0.002, "std_x": 0.002, "mean_d": 0.002, "std_d": 0.002}
POPULATIONS = ("remaining", "deposited")
#: LIGGGHTS's step as a fraction of our sub-step at the start: its restitution's error is first
#: order (2 % low at our t_c/63 for e = 0.2, ours 0.1 %), so it runs at half our step
LIGGGHTS_STEP = 0.5
WHY_ENSEMBLE = (
    "docs/model.md 10: ensemble means within two combined standard errors (floors 0.01 for "
    "fractions, 0.002 m for lengths); score = worst |difference| / allowed <= 1"
)


def soft_settings(restitution: float, quick: bool, tangential_damping: float = 0.0) -> dict:
    """Overrides of ``cluster-impact`` for the comparison: no near field, the preset's soft
    contacts written out (10 % overlap for 50 m/s, sub-steps of t_c/40: the setting ``soft``,
    pinned here so that the comparison does not move with the preset), constant e, mu_s =
    mu_d, c_t = ``tangential_damping`` c_n (0 by default: LIGGGHTS's tangential dashpot is
    not Coulomb-limited); quick: 200 particles, 0.1 s."""
    out = {
        "contact.tangential_damping": tangential_damping,
        "near_field": None,
        "contact.model": "soft",
        "integrator.method": "respa",
        "contact.approach_speed": 50.0,
        "contact.max_overlap": 0.1,
        "contact.substep_fraction": 0.025,
        "contact.law": "constant",
        "contact.restitution": restitution,
        "contact.friction_static": FRICTION,
        "contact.friction_dynamic": FRICTION,
    }
    if quick:
        out.update({"particles.count": 200, "particles.sphere_radius": 0.6, "duration": 0.1})
    return out


# --------------------------------------------------------------------------- one scene in LIGGGHTS


def _uniform(values, what: str) -> float:
    values = np.asarray(values, float)
    if values.size and not np.all(values == values[0]):
        raise ValueError(f"LIGGGHTS comparison: {what} must be equal for all particles")
    return float(values[0]) if values.size else math.nan


def liggghts_setup(sc: solver.Scene, dt: float | None = None) -> lg.Setup:
    """The :class:`verify.liggghts_bench.Setup` of a soft-contact scene: same initial state
    (``initial_state``), masses, radii, contact law, field force and wall. Refuses what the
    comparison does not cover (near field, B, springs, a velocity-dependent restitution,
    unequal radii or charges, mu_s != mu_d)."""
    c = sc.contact
    if sc.near_field is not None or sc.spring is not None:
        raise ValueError("LIGGGHTS comparison: no near field and no springs (LIGGGHTS has no such pair laws)")
    if c is None or c.model != "soft" or not c.restitution_law.constant:
        raise ValueError("LIGGGHTS comparison: soft contacts with a constant restitution")
    if c.friction_static != c.friction_dynamic:
        raise ValueError("LIGGGHTS comparison: one friction coefficient (mu_s = mu_d)")
    if sc.field is not None and any(sc.field.B):
        raise ValueError("LIGGGHTS comparison: no magnetic field")
    if sc.wall is None or sc.wall.facing != -1:
        raise ValueError("LIGGGHTS comparison: a wall facing -x")
    state = initial_state(sc)
    radius = _uniform(state.radius, "radii")
    charge = _uniform(state.charge, "charges")
    mass = float(state.mass[0])
    k_n, v_ref, m_eff = reference_stiffness(sc)
    zeta = soft_laws.damping_ratio(c.restitution_law.e0)
    if c.tangential_damping not in (0.0, 1.0):
        raise ValueError("LIGGGHTS comparison: tangential damping c_t = c_n or 0")
    materials = lg.hooke_materials(
        k_n,
        zeta,
        radius,
        mass,
        c.friction_static,
        velocity=v_ref,
        tangential_damping=c.tangential_damping == 1.0,
    )
    if dt is None:
        dt = LIGGGHTS_STEP * substep(sc, state)
    force = None
    x_from = -math.inf
    if sc.field is not None and any(sc.field.E):
        force = tuple(charge * e for e in sc.field.E)
        x_from = sc.field.E_from_x if sc.field.E_from_x is not None else -math.inf
    steps = int(round(sc.duration / dt))
    return lg.Setup(
        positions=state.R.T.copy(),
        velocities=state.V.T.copy(),
        radius=radius,
        density=sc.particles.density,
        materials=materials,
        dt=dt,
        steps=steps,
        wall_x=sc.wall.x,
        force=force,
        x_from=x_from,
        skin=c.neighbour_skin * radius,
    )


def substep(sc: solver.Scene, state=None) -> float:
    """Our sub-step at the start of the run: t_c substep_fraction, capped at 2.5 % of the
    neighbour skin per sub-step for the fastest particle (``contacts/soft.py``)."""
    state = state if state is not None else initial_state(sc)
    k_n, _, m_eff = reference_stiffness(sc)
    h = sc.contact.substep_fraction * math.pi * math.sqrt(m_eff / k_n)
    v_max = float(np.sqrt((state.V**2).sum(axis=0)).max())
    if v_max > 0.0:
        h = min(h, 0.025 * sc.contact.neighbour_skin * float(state.radius.min()) / v_max)
    return h


def liggghts_populations(sc: solver.Scene, s: lg.Setup, out: lg.Output) -> tuple[dict, dict]:
    """Figures of merit of LIGGGHTS's final state, as ``solver.result.populations`` computes
    ours: the remaining particles (inside the window) and the deposited ones."""
    n0 = s.positions.shape[0]
    P = out.positions
    half = 0.5 * sc.wall.window
    inside = (np.abs(P[:, 1]) <= half) & (np.abs(P[:, 2]) <= half)
    P = P[inside]
    mass = np.full(P.shape[0], s.density * 4.0 / 3.0 * math.pi * s.radius**3)
    removed = n0 - P.shape[0]
    d_tar = sc.output.d_tar if sc.output.d_tar is not None else 2.0 * sc.particles.sphere_radius
    fom = figures_of_merit(P, mass, d_tar, n0, removed)
    skin = max(sc.contact.skin, 1e-3)
    dep = deposited_mask(P, np.full(P.shape[0], s.radius), sc.wall.x, sc.wall.facing, skin)
    fom_dep = figures_of_merit(P[dep], mass[dep], d_tar, n0, removed)
    return fom, fom_dep


def _figures(fom: dict, wall_x: float) -> dict:
    return {
        "deposition_fraction": fom["deposition_fraction"],
        "x_from_wall": wall_x - fom["mean_x"],
        "std_x": fom["std_x"],
        "mean_d": fom["mean_d"],
        "std_d": fom["std_d"],
        "count": fom["count"],
    }


# --------------------------------------------------------------------------- ensembles


def ensemble(
    restitution: float,
    quick: bool,
    seeds=SEEDS,
    overrides: dict | None = None,
    log=None,
    tangential_damping: float = 0.0,
) -> dict:
    """Both codes on every seed: per seed and code, the figures of both populations and the
    wall time. Returns {"ours": [...], "liggghts": [...], "setup": {...}}."""
    out: dict = {"ours": [], "liggghts": [], "seeds": list(seeds)}
    for seed in seeds:
        sc = scene(
            "cluster-impact",
            {**soft_settings(restitution, quick, tangential_damping), "seed": seed},
            overrides,
        )
        s = liggghts_setup(sc)
        t0 = time.perf_counter()
        res = solver.run(sc)
        ours_s = time.perf_counter() - t0
        lo = lg.run(s)
        fom, dep = liggghts_populations(sc, s, lo)
        wall_x = sc.wall.x
        out["ours"].append(
            {
                "remaining": _figures(res.fom, wall_x),
                "deposited": _figures(res.fom_deposited, wall_x),
                "status": res.status,
                "seconds": ours_s,
                "removed": res.fom["removed"],
            }
        )
        out["liggghts"].append(
            {
                "remaining": _figures(fom, wall_x),
                "deposited": _figures(dep, wall_x),
                "seconds": lo.seconds,
                "removed": fom["removed"],
            }
        )
        if log:
            log(
                f"    liggghts e={restitution:g} seed {seed}: ours {ours_s:.1f} s, "
                f"liggghts {lo.seconds:.1f} s"
            )
        if "setup" not in out:
            out["setup"] = {
                "particles": s.positions.shape[0],
                "duration_s": sc.duration,
                "dt_s": s.dt,
                "steps": s.steps,
                "model": s.materials.model,
                "k_n": s.materials.k_n,
                "zeta": s.materials.zeta,
                "liggghts_check": s.materials.check(),
                "coefficientRestitution": (s.materials.restitution if s.materials.model == "hooke" else None),
                "pair_style": f"gran model {s.materials.model} tangential history " + s.materials.settings(),
            }
    return out


def compare(ens: dict) -> dict:
    """Per population and figure: both ensemble means, their standard errors, the difference,
    the allowed difference max(2 sqrt(se_a^2 + se_b^2), floor) and the score; the worst."""
    per: dict = {}
    worst, worst_name = 0.0, None
    for pop in POPULATIONS:
        for fig, floor in FIGURES.items():
            a = np.array([r[pop][fig] for r in ens["ours"]], float)
            b = np.array([r[pop][fig] for r in ens["liggghts"]], float)
            a, b = a[np.isfinite(a)], b[np.isfinite(b)]
            if a.size < 2 or b.size < 2:
                per[f"{pop} {fig}"] = {"score": math.inf}
                worst, worst_name = math.inf, f"{pop} {fig}"
                continue
            se_a = a.std(ddof=1) / math.sqrt(a.size)
            se_b = b.std(ddof=1) / math.sqrt(b.size)
            diff = float(a.mean() - b.mean())
            allowed = max(2.0 * math.sqrt(se_a**2 + se_b**2), floor)
            score = abs(diff) / allowed
            per[f"{pop} {fig}"] = {
                "ours": float(a.mean()),
                "liggghts": float(b.mean()),
                "se_ours": float(se_a),
                "se_liggghts": float(se_b),
                "difference": diff,
                "allowed": allowed,
                "score": score,
            }
            if score > worst:
                worst, worst_name = score, f"{pop} {fig}"
    return {"per_figure": per, "score": worst, "worst": worst_name}


# --------------------------------------------------------------------------- binary impacts


def binary(restitution: float, kind: str, speed: float, fraction: float, phases: int = 8) -> dict:
    """e of a head-on pair (``kind = "pair"``, relative speed ``speed``) or a wall impact
    (``"wall"``) in both codes, the sub-step a ``fraction`` of t_c; LIGGGHTS over ``phases``
    arrival phases (its mean, min and max)."""
    base = soft_settings(restitution, False)
    base = {k: v for k, v in base.items() if not k.startswith("particles.") and k != "duration"}
    common = {**base, "contact.substep_fraction": fraction, "output.trace": [], "analysis": "none"}
    if kind == "pair":
        sc = scene(
            "head-on",
            {
                **common,
                "particles.velocities": [[speed / 2, 0, 0], [-speed / 2, 0, 0]],
                "duration": 0.3 / (speed / 2) + 0.002,
                "near_field": None,
            },
        )
    else:
        sc = scene(
            "wall-impact",
            {
                **common,
                "particles.velocities": [[speed, 0, 0]],
                "duration": 1.0 / speed + 0.002,
                "field": None,
                "near_field": None,
            },
        )
    res = solver.run(sc)
    if kind == "pair":
        e_ours = float(res.velocities[1, 0] - res.velocities[0, 0]) / speed
    else:
        e_ours = -float(res.velocities[0, 0]) / speed
    a = sc.particles.radius
    mass = sc.particles.density * 4.0 / 3.0 * math.pi * a**3
    k_n, v_ref, m_eff = reference_stiffness(sc)
    t_c = math.pi * math.sqrt(m_eff / k_n)
    h = fraction * t_c
    mat = lg.hooke_materials(k_n, soft_laws.damping_ratio(restitution), a, mass, FRICTION, velocity=v_ref)
    steps = int(3.0 * t_c / h) + 20
    es = []
    for k in range(phases):
        lead = speed * (5.0 + (k + 0.5) / phases) * h  # the gap closes within step 6 (not on a boundary)
        if kind == "pair":
            s = lg.Setup(
                np.array([[0.0, 0, 0], [2 * a + lead, 0, 0]]),
                np.array([[speed / 2, 0, 0], [-speed / 2, 0, 0]]),
                a,
                sc.particles.density,
                mat,
                h,
                steps,
                wall_x=10.0,
            )
            o = lg.run(s)
            es.append(float(o.velocities[1, 0] - o.velocities[0, 0]) / speed)
        else:
            s = lg.Setup(
                np.array([[6.0 - a - lead, 0, 0]]),
                np.array([[speed, 0, 0]]),
                a,
                sc.particles.density,
                mat,
                h,
                steps,
                wall_x=6.0,
            )
            o = lg.run(s)
            es.append(-float(o.velocities[0, 0]) / speed)
    return {
        "kind": kind,
        "speed": speed,
        "substep_fraction": fraction,
        "e_law": restitution,
        "ours": e_ours,
        "liggghts_mean": float(np.mean(es)),
        "liggghts_min": float(np.min(es)),
        "liggghts_max": float(np.max(es)),
        "model": mat.model,
    }


def sliding(tangential_damping: float, speed: float = 5.0) -> dict:
    """docs/model.md 8.1 in both codes: a sphere resting on the wall under q E = 1000 N slides
    from ``speed`` m/s with mu = 0.2; the exact distance is m v^2 / (2 mu q E)."""
    base = soft_settings(0.5, False, tangential_damping)
    base = {k: v for k, v in base.items() if not k.startswith("particles.") and k != "duration"}
    k_n, v_ref, m_eff = reference_stiffness(scene("sliding", {**base, "near_field": None}))
    a = 0.05
    x0 = 6.0 - a + 1000.0 / k_n
    sc = scene(
        "sliding",
        {
            **base,
            "near_field": None,
            "particles.positions": [[x0, 0.0, 0.0]],
            "particles.velocities": [[0.0, speed, 0.0]],
            "analysis": "none",
            "output.trace": [],
            "duration": 0.1,
        },
    )
    res = solver.run(sc)
    s = liggghts_setup(sc)
    out = lg.run(s)
    mass = float(initial_state(sc).mass[0])
    exact = mass * speed**2 / (2.0 * FRICTION * 1000.0)
    return {
        "exact": exact,
        "ours": float(res.positions[0, 1]),
        "liggghts": float(out.positions[0, 1]),
        "dt_liggghts": s.dt,
        "tangential_damping": tangential_damping,
    }


# --------------------------------------------------------------------------- the case

#: sub-step fractions of t_c of the binary rows, with the tolerances (relative error of e)
#: of ours (second order, with its start-of-contact correction) and of LIGGGHTS (first order)
BINARY_STEPS = {1 / 40: (3e-3, 0.05), 1 / 160: (1e-3, 0.01)}
WHY_BINARY = (
    "the clipped model's e is the law's; sub-step error second order for ours (start-of-contact "
    "correction), first order for LIGGGHTS (dashpot at the half-step velocity): measured 1.8e-3 and "
    "3.3 % at t_c/40, 1.1e-4 and 0.8 % at t_c/160 (head-on, e = 0.2)"
)


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("liggghts", "Soft contacts against LIGGGHTS 3.8 (no near field)", SECTION)
    reason = lg.unavailable_reason()
    if reason is not None:
        cr.rows.append(
            row(
                "LIGGGHTS comparison (skipped: no liggghts)",
                "liggghts installed",
                "not installed",
                0.0,
                kind="match",
                error=0.0,
                passed=True,
                verdict="skipped",
                justification=reason,
                section=SECTION,
                notes=reason,
            )
        )
        cr.notes.append(f"skipped: {reason}")
        return cr
    data: dict = {"binary": [], "sliding": [], "ensembles": {}}
    phases = 4 if quick else 8
    for e in RESTITUTIONS:
        for kind in ("pair", "wall"):
            for fraction, (tol_ours, tol_lg) in BINARY_STEPS.items():
                b = binary(e, kind, 10.0, fraction, phases)
                data["binary"].append(b)
                what = "head-on pair" if kind == "pair" else "wall impact"
                name = f"{what} at 10 m/s, e = {e:g}, t_c/{1 / fraction:g}"
                cr.rows.append(
                    row(f"{name}: ours", e, b["ours"], tol_ours, section=SECTION, justification=WHY_BINARY)
                )
                cr.rows.append(
                    row(
                        f"{name}: LIGGGHTS (mean over {phases} arrival phases)",
                        e,
                        b["liggghts_mean"],
                        tol_lg,
                        section=SECTION,
                        justification=WHY_BINARY,
                        notes=(
                            f"over the phases {b['liggghts_min']:.4f} to {b['liggghts_max']:.4f} "
                            f"({b['model']})"
                        ),
                    )
                )
            # the observed order of the error in e between the two sub-steps
            pair_of = [b for b in data["binary"] if b["kind"] == kind and b["e_law"] == e]
            steps = [b["substep_fraction"] for b in pair_of]
            for code, key, order in (("ours", "ours", 2.0), ("LIGGGHTS", "liggghts_mean", 1.0)):
                errors = [abs(b[key] / e - 1.0) for b in pair_of]
                fit = observed_order(steps, errors)["fit"]
                cr.rows.append(
                    row(
                        f"{what} at 10 m/s, e = {e:g}: {code}'s observed order of the error in e "
                        f"(t_c/{1 / steps[0]:g} to t_c/{1 / steps[-1]:g})",
                        order,
                        fit,
                        0.15,
                        kind="absolute",
                        section=SECTION,
                        justification=(
                            "ours: velocity Verlet with the start-of-contact correction (2); "
                            "LIGGGHTS: dashpot at the half-step velocity (1); 0.15 is the issue's "
                            "bound on observed orders"
                        ),
                        extra={"errors": errors, "substep_fractions": steps},
                    )
                )
    for damping in (0.0, 1.0):
        sl = sliding(damping)
        data["sliding"].append(sl)
        if damping == 0.0:
            for code in ("ours", "liggghts"):
                cr.rows.append(
                    row(
                        f"sliding on the wall from 5 m/s, q E = 1000 N, mu = 0.2, c_t = 0: {code} distance",
                        sl["exact"],
                        sl[code],
                        5e-3,
                        section="8.1, 10",
                        units="m",
                        justification="docs/model.md 8.1: the slide distance within 0.5 %",
                    )
                )
        else:
            cr.notes.append(
                f"With c_t = c_n LIGGGHTS slides {sl['liggghts']:.5f} m (exact {sl['exact']:.5f}, ours "
                f"{sl['ours']:.5f}): its tangential dashpot acts unlimited (-gamma_t v_t, kN) whenever "
                "the spring part is below mu F_n, as in a contact's first step; ours limits spring and "
                "dashpot together. So the ensembles compare c_t = 0 in both codes."
            )
    for e in RESTITUTIONS:
        ens = ensemble(e, quick, SEEDS, overrides)
        cmp_ = compare(ens)
        data["ensembles"][f"{e:g}"] = {
            "setup": ens["setup"],
            "comparison": cmp_,
            "seconds_ours": [r["seconds"] for r in ens["ours"]],
            "seconds_liggghts": [r["seconds"] for r in ens["liggghts"]],
            "status_ours": [r["status"] for r in ens["ours"]],
            "removed_ours": [r["removed"] for r in ens["ours"]],
            "removed_liggghts": [r["removed"] for r in ens["liggghts"]],
        }
        setup = ens["setup"]
        cr.rows.append(
            row(
                f"cluster-impact without near field, e = {e:g}, mu = {FRICTION:g}, c_t = 0: ensemble "
                "figures of ours and LIGGGHTS agree (score)",
                0.0,
                cmp_["score"],
                1.0,
                kind="bound",
                section=SECTION,
                justification=WHY_ENSEMBLE,
                notes=(
                    f"worst figure: {cmp_['worst']}; {len(SEEDS)} seeds, N = {setup['particles']}, "
                    f"{setup['duration_s']:g} s, LIGGGHTS {setup['model']} at dt = {setup['dt_s']:.3g} s"
                ),
                extra={"per_figure": cmp_["per_figure"]},
            )
        )
    cr.data = data
    cr.notes.append(
        "LIGGGHTS has one friction coefficient: mu_s = mu_d = 0.2 in both codes; constant "
        "restitution, so that both use one damping per contact kind."
    )
    return cr
