"""Validation of a scene: every value against its allowed range [docs/model.md §1-7]."""

from __future__ import annotations

import math

from .checks import _check_range, _choice, _fail
from .tables import ANALYSES, CONTACT_MODELS, METHODS, NEAR_FIELD_METHODS, Scene


def validate(scene: Scene) -> None:
    """Check every value against its allowed range; raise :class:`SceneError`."""
    _check_range("duration", scene.duration, 0.0, low_open=True)
    if not math.isfinite(scene.duration):
        raise _fail("duration", scene.duration, "expected a finite number of seconds")
    _check_range("seed", scene.seed, 0)
    _choice("analysis", scene.analysis, ANALYSES)

    p = scene.particles
    _choice("particles.generator", p.generator, ("rsa-sphere", "list"))
    _check_range("particles.radius", p.radius, 0.0, low_open=True)
    _check_range("particles.density", p.density, 0.0, low_open=True)
    if p.generator == "rsa-sphere":
        _check_range("particles.count", p.count, 1)
        _check_range("particles.sphere_radius", p.sphere_radius, 0.0, low_open=True)
        _check_range("particles.max_attempts", p.max_attempts, 1)
        if p.sphere_radius < p.radius:
            raise _fail(
                "particles.sphere_radius",
                p.sphere_radius,
                f"must be at least particles.radius = {p.radius:g}",
            )
        for key in ("positions", "velocities", "radii", "charges"):
            if getattr(p, key):
                raise _fail(
                    f"particles.{key}", getattr(p, key), "only allowed with particles.generator = 'list'"
                )
    else:
        n = len(p.positions)
        if n == 0:
            raise _fail("particles.positions", p.positions, "list generator needs positions")
        if p.count not in (0, n):
            raise _fail("particles.count", p.count, f"must equal the {n} listed positions")
        for key in ("velocities", "radii", "charges"):
            value = getattr(p, key)
            if value and len(value) != n:
                raise _fail(f"particles.{key}", value, f"expected {n} entries, one per position")
        for k, a in enumerate(p.radii):
            _check_range(f"particles.radii[{k}]", a, 0.0, low_open=True)

    if scene.near_field is not None:
        nf = scene.near_field
        for key in ("alpha1", "alpha2", "augment_delta"):
            _check_range(f"near_field.{key}", getattr(nf, key), 0.0)
        _choice("near_field.method", nf.method, NEAR_FIELD_METHODS)
        # theta < 1: a group is never accepted by a node that contains it (docs/model.md §2.6)
        _check_range("near_field.theta", nf.theta, 0.0, 1.0, high_open=True)
        _check_range("near_field.direct_within", nf.direct_within, 0.0)
        _check_range("near_field.leaf_size", nf.leaf_size, 1, 4096)
    if scene.spring is not None:
        s = scene.spring
        _check_range("spring.stiffness", s.stiffness, 0.0)
        if not s.pairs:
            raise _fail("spring.pairs", s.pairs, "at least one [i, j] pair")
        n = particle_count(scene)
        for i, j in s.pairs:
            if not (0 <= i < n and 0 <= j < n) or i == j:
                raise _fail("spring.pairs", [i, j], f"two distinct indices in 0..{n - 1}")
        if s.rest_length is not None:
            _check_range("spring.rest_length", s.rest_length, 0.0)
    if scene.field is not None and scene.field.E_from_x is not None:
        if not math.isfinite(scene.field.E_from_x):
            raise _fail("field.E_from_x", scene.field.E_from_x, "a finite x, or omit it")
    if scene.wall is not None:
        w = scene.wall
        if w.facing not in (-1, 1):
            raise _fail("wall.facing", w.facing, "allowed: -1 (domain x < wall.x) or 1")
        _check_range("wall.penalty_stiffness", w.penalty_stiffness, 0.0)
        _check_range("wall.penalty_exponent", w.penalty_exponent, 1.0)
        _check_range("wall.window", w.window, 0.0, low_open=True)
    if scene.contact is not None:
        c = scene.contact
        _check_range("contact.restitution", c.restitution, 0.0, 1.0)
        _check_range("contact.restitution_min", c.restitution_min, 0.0, 1.0)
        _check_range("contact.v_star", c.v_star, 0.0, low_open=True)
        _choice("contact.law", c.law, ("velocity", "constant"))
        _check_range("contact.friction_dynamic", c.friction_dynamic, 0.0)
        _check_range("contact.friction_static", c.friction_static, 0.0)
        if c.friction_dynamic > c.friction_static:
            raise _fail(
                "contact.friction_dynamic",
                c.friction_dynamic,
                f"must not exceed contact.friction_static = {c.friction_static:g}",
            )
        _check_range("contact.gamma", c.gamma, 0.0, 0.01, low_open=True)
        _check_range("contact.skin", c.skin, 0.0, 0.5)
        _check_range("contact.slop", c.slop, 0.0, 0.5)
        _check_range("contact.bias", c.bias, 0.0, 1.0)
        _choice("contact.solver", c.solver, ("sequential", "single-pass"))
        _choice("contact.rule", c.rule, ("split", "paper"))
        _check_range("contact.max_passes", c.max_passes, 1)
        _check_range("contact.max_passes_load", c.max_passes_load, 1)
        _check_range("contact.pass_tolerance", c.pass_tolerance, 0.0, low_open=True)
        _check_range("contact.position_tolerance", c.position_tolerance, 0.0)
        _check_range("contact.relaxation", c.relaxation, 0.0, 2.0, low_open=True, high_open=True)
        _choice("contact.model", c.model, CONTACT_MODELS)
        _check_range("contact.stiffness", c.stiffness, 0.0)
        _check_range("contact.max_overlap", c.max_overlap, 0.0, 0.5, low_open=True)
        _check_range("contact.approach_speed", c.approach_speed, 0.0)
        _check_range("contact.tangential_stiffness", c.tangential_stiffness, 0.0, low_open=True)
        _check_range("contact.tangential_damping", c.tangential_damping, 0.0)
        _check_range("contact.substep_fraction", c.substep_fraction, 0.0, 0.5, low_open=True)
        _check_range("contact.neighbour_skin", c.neighbour_skin, 0.0, 2.0, low_open=True)
        soft = c.model == "soft"
        if soft and scene.integrator.method != "respa":
            raise _fail(
                "integrator.method",
                scene.integrator.method,
                "soft contacts (contact.model = 'soft') need 'respa' (contacts in sub-steps of the contact "
                "time, docs/model.md §10); the impulse integrators cannot step them",
            )
        if soft and c.rule != "split":
            raise _fail("contact.rule", c.rule, "an impulse rule; with contact.model = 'soft' leave it out")

    g = scene.integrator
    _choice("integrator.method", g.method, METHODS)
    if g.method == "respa" and (scene.contact is None or scene.contact.model != "soft"):
        raise _fail(
            "integrator.method",
            g.method,
            "'respa' is the sub-stepping integrator of soft contacts: set contact.model = 'soft'",
        )
    _check_range("integrator.outer_displacement", g.outer_displacement, 0.0, low_open=True)
    _check_range("integrator.outer_dt", g.outer_dt, 0.0, low_open=True)
    _check_range("integrator.closing_displacement", g.closing_displacement, 0.0, low_open=True)
    _check_range("integrator.slide_tolerance", g.slide_tolerance, 0.0, low_open=True)
    _check_range("integrator.phi", g.phi, 0.0, 1.0)
    _check_range("integrator.dt0", g.dt0, 0.0, low_open=True)
    _check_range("integrator.dt_max", g.dt_max, 0.0, low_open=True)
    _check_range("integrator.dt_min", g.dt_min, 0.0, low_open=True)
    if g.method == "adaptive-phi" and g.dt0 > g.dt_max:
        raise _fail("integrator.dt0", g.dt0, f"must not exceed integrator.dt_max = {g.dt_max:g}")
    _check_range("integrator.tol", g.tol, 0.0, low_open=True)
    _check_range("integrator.k_desired", g.k_desired, 2)
    _check_range("integrator.p", g.p, 0.0, low_open=True)
    _check_range("integrator.max_iterations", g.max_iterations, 1)
    _check_range("integrator.max_rejections", g.max_rejections, 1)
    _check_range("integrator.growth_max", g.growth_max, 1.0)
    _check_range("integrator.reject_shrink", g.reject_shrink, 0.0, 1.0, low_open=True, high_open=True)
    _choice("integrator.impulse_entry", g.impulse_entry, ("split", "paper"))
    _choice("integrator.step_law", g.step_law, ("consistent", "paper"))
    _choice("integrator.predictor", g.predictor, ("explicit", "none"))
    _choice("integrator.field_edge", g.field_edge, ("frozen", "iterate"))
    _check_range("integrator.resolution_steps", g.resolution_steps, 1)
    if g.method == "verlet" and scene.field is not None and any(scene.field.B):
        raise _fail(
            "integrator.method",
            g.method,
            "velocity Verlet needs B = 0 (Lorentz force is velocity dependent); use 'boris'",
        )

    o = scene.output
    if o.d_tar is not None:
        _check_range("output.d_tar", o.d_tar, 0.0, low_open=True)
    _check_range("output.snapshot_every", o.snapshot_every, 0)
    _check_range("output.ledger_every", o.ledger_every, 1)
    n = particle_count(scene)
    for k in o.trace:
        if not 0 <= k < n:
            raise _fail("output.trace", list(o.trace), f"indices in 0..{n - 1}")
    _check_range("budget.wall_time", scene.budget.wall_time, 0.0)
    _check_range("budget.max_steps", scene.budget.max_steps, 0)


def particle_count(scene: Scene) -> int:
    p = scene.particles
    return p.count if p.generator == "rsa-sphere" else len(p.positions)
