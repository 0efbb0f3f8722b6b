"""The result of a run [docs/model.md §6, 9]: :class:`RunResult` and how it is assembled.

Figures of merit for both populations (the particles that remain, the deposited ones),
the ledger, step statistics, overlaps, timings, warnings (coarse steps), traces and
snapshots; ``analysis`` holds the preset's own comparison with its closed form
(``solver/analysis.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .fom import deposited_mask, figures_of_merit
from .kernels import body
from .kernels.friction import stop_steps
from .scene import Scene
from .state import State


@dataclass
class RunResult:
    """Everything a run produced. Arrays: positions/velocities (n, 3) for the remaining
    particles (``ids`` their scene indices); ``removed_ids`` the ones that left."""

    scene: Scene
    status: str
    message: str
    t: float
    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    masses: np.ndarray
    ids: np.ndarray
    removed_ids: np.ndarray
    fom: dict
    fom_deposited: dict
    steps: dict
    ledger: dict
    overlap: dict
    timing: dict
    warnings: list
    analysis: dict
    wall_time_s: float
    snapshots: list = field(default_factory=list)
    traces: dict = field(default_factory=dict)
    dt_series: np.ndarray = field(default_factory=lambda: np.zeros(0))
    complete: bool = True
    #: the contact model and its parameters as run (stiffness, contact time, sub-step ...)
    contact_model: dict = field(default_factory=dict)
    #: how the near-field sum ran: method, theta, the tree's measured force error at the
    #: start and the end (solver/near_field.py); empty without a near field
    near_field: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """A JSON-ready summary (what ``solver run --json`` prints)."""
        return jsonable(
            {
                "scene": self.scene.name,
                "status": self.status,
                "message": self.message,
                "complete": self.complete,
                "t": self.t,
                "fom": self.fom,
                "fom_deposited": self.fom_deposited,
                "steps": self.steps,
                "ledger": self.ledger,
                "overlap": self.overlap,
                "timing": self.timing,
                "warnings": self.warnings,
                "analysis": self.analysis,
                "wall_time_s": self.wall_time_s,
                "contact_model": self.contact_model,
                "near_field": self.near_field,
            }
        )


def jsonable(value):
    """``value`` with numpy scalars and arrays as plain Python, non-finite floats as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    return value


def default_d_tar(scene: Scene, state: State) -> float:
    """d_tar when the scene sets none: twice the droplet radius for an RSA droplet, else
    twice the largest initial distance from the centroid plus the largest radius."""
    if scene.output.d_tar is not None:
        return scene.output.d_tar
    if scene.particles.generator == "rsa-sphere":
        return 2.0 * scene.particles.sphere_radius
    p0 = np.asarray(scene.particles.positions, float)
    return 2.0 * float(np.linalg.norm(p0 - p0.mean(axis=0), axis=1).max()) + float(
        state.radius.max() if state.count else 0.0
    )


def coarse_step_warnings(scene: Scene, state: State, stops: list, order: int, adaptive: bool) -> list[str]:
    """Warnings that the step is too coarse for the physics it resolved [docs/model.md §4].

    A friction stop taking N steps puts its slide distance off by about 100 / N^order %
    (order 2: the trapezoidal rule, Verlet, Boris; order 1: Euler, backward Euler, the
    paper's impulse entry, whose error is 1/N: a stop in N steps of constant
    deceleration slides s/N too far). The warning fires where that exceeds what a
    second-order method makes with ``resolution_steps`` steps (100 / resolution_steps^2 %)
    and recommends the step that reaches it; a short slide needs fewer steps, as many as
    bring its distance error below ``slide_tolerance`` radii (``kernels.friction.stop_steps``,
    the rule of the step limits). A gyration turn resolved by fewer than
    ``resolution_steps`` steps warns too.
    """
    g = scene.integrator
    out = []
    if stops:
        long_steps = math.ceil(g.resolution_steps ** (2.0 / order) - 1e-9)

        def needed(stop) -> int:
            return int(stop_steps(stop[2], 1.0, long_steps, order, g.slide_tolerance))

        short = [s for s in stops if s[1] < needed(s)]
        if short:
            worst = min(short, key=lambda s: s[1] / needed(s))
            dt_rec = worst[0] / needed(worst)
            out.append(
                f"coarse step: {len(short)} friction stop(s) resolved by fewer steps than they need "
                f"(a method of order {order}; worst: a slide of {worst[0]:.3g} s, {worst[2]:.2g} radii, in "
                f"{worst[1]} steps of the {needed(worst)} it needs, "
                f"its distance may be off by up to about {100.0 / worst[1] ** order:.2g} %); "
                f"recommended dt_max <= {dt_rec:.3g} s"
            )
    if scene.field is not None and any(scene.field.B) and state.count:
        omega = float(np.max(np.abs(state.charge) * state.inv_mass)) * float(np.linalg.norm(scene.field.B))
        dt_used = g.dt_max if adaptive else g.dt0
        if omega * dt_used > 2.0 * math.pi / g.resolution_steps:
            out.append(
                f"coarse step: gyration |omega| dt = {omega * dt_used:.3g} resolves a turn by "
                f"{2 * math.pi / (omega * dt_used):.1f} steps; recommended dt <= "
                f"{2 * math.pi / (omega * g.resolution_steps):.3g} s"
            )
    return out


def populations(scene: Scene, state: State, initial_count: int, removed: int) -> tuple[dict, dict]:
    """Figures of merit of the remaining and of the deposited particles [docs/model.md §6]."""
    positions = state.R.T
    d_tar = default_d_tar(scene, state)
    fom = figures_of_merit(positions, state.mass, d_tar, initial_count, removed)
    fom["d_tar"] = d_tar
    if scene.wall is not None and state.count:
        skin = scene.contact.skin if scene.contact is not None else 1e-3
        dep = deposited_mask(positions, state.radius, scene.wall.x, scene.wall.facing, max(skin, 1e-3))
    else:
        dep = np.zeros(state.count, bool)
    fom_dep = figures_of_merit(positions[dep], state.mass[dep], d_tar, initial_count, removed)
    fom_dep["d_tar"] = d_tar
    return fom, fom_dep


def overlap_report(
    scene: Scene, state: State, contacts, run_max_overlap: float, run_max_penetration: float
) -> dict:
    """Final and run-wide largest pair overlaps and wall penetrations (fractions of the radius)."""
    largest, mean, count = contacts.overlaps(state) if contacts is not None else (0.0, 0.0, 0)
    if contacts is not None and hasattr(contacts, "describe"):
        # a model that tracks its overlaps inside its sub-steps sees the deepest ones
        seen = contacts.describe()
        run_max_overlap = max(run_max_overlap, seen.get("run_max_pair_overlap", 0.0))
        run_max_penetration = max(run_max_penetration, seen.get("run_max_wall_penetration", 0.0))
    if scene.wall is not None and state.count:
        w = scene.wall
        _, deepest, mean_pen = body.wall_penalty_energy(state.R, state.radius, w.x, float(w.facing), 1.0, 1.0)
        a = float(state.radius.min())
    else:
        deepest = mean_pen = 0.0
        a = 1.0
    return {
        "final_max_pair_overlap": largest,
        "final_mean_pair_overlap": mean,
        "final_overlapping_pairs": count,
        "final_max_wall_penetration": deepest / a,
        "final_mean_wall_penetration": mean_pen / a,
        "run_max_pair_overlap": max(run_max_overlap, largest),
        "run_max_wall_penetration": max(run_max_penetration, deepest / a),
        "units": "fractions of the particle radius",
    }


def timing_report(wall: float, kernel_s: float, contacts) -> dict:
    timing = {
        "near_field_kernel_s": kernel_s,
        "contact_detection_s": contacts.detect_seconds if contacts is not None else 0.0,
        "contact_solve_s": contacts.solve_seconds if contacts is not None else 0.0,
    }
    timing["rest_s"] = max(wall - sum(timing.values()), 0.0)
    timing["outside_kernel_fraction"] = 1.0 - timing["near_field_kernel_s"] / max(wall, 1e-300)
    return timing
