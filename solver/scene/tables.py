"""The scene's tables: frozen, validated dataclasses, one per TOML table [docs/model.md §1-7].

Units are SI: m, s, kg, C, N/C (E), T (B), N/m^beta (penalty stiffness).
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field
from typing import Any

from ..laws.contact import RestitutionLaw
from .checks import Vector


@dataclass(frozen=True, kw_only=True)
class Particles:
    """Initial particles [docs/model.md §1, 7].

    ``generator = "rsa-sphere"``: ``count`` spheres of equal ``radius`` placed without
    overlap by random sequential addition (seeded by the scene's ``seed``) inside a
    sphere of radius ``sphere_radius`` (m) centred at ``center``; all move with
    ``velocity`` (m/s). ``generator = "list"``: explicit ``positions`` (m) and
    ``velocities`` (m/s), one [x, y, z] per particle; ``radii`` and ``charges``
    optional per-particle lists overriding ``radius`` and ``charge``.
    Mass m = density * 4/3 pi a^3 (kg); charge in C.
    """

    generator: str = "rsa-sphere"
    count: int = 0
    radius: float = 0.05
    density: float = 2000.0
    charge: float = 1.0
    velocity: Vector = (0.0, 0.0, 0.0)
    center: Vector = (0.0, 0.0, 0.0)
    sphere_radius: float = 1.0
    max_attempts: int = 1_000_000
    positions: tuple[Vector, ...] = ()
    velocities: tuple[Vector, ...] = ()
    radii: tuple[float, ...] = ()
    charges: tuple[float, ...] = ()


@dataclass(frozen=True, kw_only=True)
class NearField:
    """Empirical near-field pair law [docs/model.md §2]: (alpha1 d^-beta1 - alpha2 d^-beta2) n_ij.

    The optional short-range augmentation alpha_a d^beta_a n_ij for
    d <= (a_i + a_j) delta_a is off unless ``augment_alpha`` is non-zero.

    How the sum over pairs is evaluated [docs/model.md §2.6]: ``method`` "direct" (every
    pair, exact), "tree" (Barnes-Hut octree with opening angle ``theta``, 0 <= theta < 1;
    theta = 0 is the direct sum) or "auto" (direct below :data:`solver.near_field.TREE_CROSSOVER_N`
    particles, else the tree with theta chosen at the start for a median relative force
    error <= 1e-3 and a 99th percentile <= 1e-2). Pairs closer than ``direct_within``
    radii (of the largest particle) are always summed directly; ``leaf_size`` particles
    at most per tree leaf.
    """

    alpha1: float = 0.5
    beta1: float = 1.0
    alpha2: float = 0.25
    beta2: float = 2.0
    augment_alpha: float = 0.0
    augment_beta: float = 1.0
    augment_delta: float = 1.0
    method: str = "direct"
    theta: float = 0.4
    direct_within: float = 4.0
    leaf_size: int = 16


@dataclass(frozen=True, kw_only=True)
class Spring:
    """Linear springs k (d - L0) n_ij between listed pairs [docs/model.md §2, 8.2].

    ``rest_length`` (m) defaults to each pair's starting distance.
    """

    pairs: tuple[tuple[int, int], ...] = ()
    stiffness: float = 1.0
    rest_length: float | None = None


@dataclass(frozen=True, kw_only=True)
class Field:
    """Static external fields [docs/model.md §2]: F = q (E + v x B).

    E (N/C) acts where x >= ``E_from_x`` (m; omit for everywhere), B (T) everywhere.
    """

    E: Vector = (0.0, 0.0, 0.0)
    B: Vector = (0.0, 0.0, 0.0)
    E_from_x: float | None = None


@dataclass(frozen=True, kw_only=True)
class Wall:
    """The substrate: the plane x = ``x``, with the domain on the side ``facing``.

    ``facing = -1``: the domain is x < wall.x (the reference scene: wall at x = 6
    facing -x). Penalty [docs/model.md §2]: K delta^beta (N) for a penetration delta (m),
    a soft backstop; the contact impulses carry the loads. ``window`` (m): particles
    farther than window/2 from the target axis in y or z are removed [docs/model.md §6].
    """

    x: float = 6.0
    facing: int = -1
    penalty_stiffness: float = 1.0e8
    penalty_exponent: float = 2.0
    window: float = 10.0


@dataclass(frozen=True, kw_only=True)
class Contact:
    """Contacts [docs/model.md §3, 10]: restitution, stick/slip friction, the contact model.

    ``model = "impulse"`` (default): impulsive contacts resolved once per step by
    ``rule`` (below). ``model = "soft"``: regularised spheres (docs/model.md §10), a linear
    spring-dashpot clipped at zero with the damping that gives the law's e, Cundall-Strack
    friction; needs ``integrator.method = "respa"``. Its stiffness: ``stiffness`` (N/m),
    or when 0 the one at which two reference spheres meeting at ``approach_speed`` (m/s;
    0: the largest initial speed) overlap by at most ``max_overlap`` radii; k_t =
    ``tangential_stiffness`` k_n; tangential damping c_t = ``tangential_damping`` c_n;
    sub-step ``substep_fraction`` of the contact time; neighbour list skin
    ``neighbour_skin`` radii.

    Restitution law ``velocity``: e = max(e0 (1 - dv_n / v_star), e_min) with
    e0 = ``restitution``; ``constant``: e = ``restitution`` for every impact.
    ``friction_static`` (mu_s) >= ``friction_dynamic`` (mu_d). ``gamma``: collision
    duration as a fraction of the step (0 < gamma <= 0.01). ``skin`` and ``slop``
    are fractions of the smaller radius. ``solver = "sequential"``: Gauss-Seidel
    passes until the impulses change by less than ``pass_tolerance`` of their size,
    or until a pass changes no relative velocity by more than ``position_tolerance``
    radii per step (at most ``max_passes``; the load phase, warm-started from the
    previous step so that its passes go on from step to step, at most
    ``max_passes_load``); ``relaxation``: over-relaxation factor
    of the passes; ``"single-pass"``: one pass, as in the paper.
    ``rule = "paper"``: the paper's impulse and stick test taken literally
    (geometric detection, one pass, impulses applied as one jump) for comparison.
    ``particles``/``wall``: which contact kinds are on.
    """

    restitution: float = 0.5
    restitution_min: float = 0.2
    v_star: float = 10.0
    law: str = "velocity"
    friction_static: float = 0.2
    friction_dynamic: float = 0.1
    gamma: float = 0.01
    skin: float = 1.0e-3
    slop: float = 1.0e-3
    bias: float = 0.2
    solver: str = "sequential"
    max_passes: int = 200
    max_passes_load: int = 30
    pass_tolerance: float = 1.0e-6
    relaxation: float = 1.0
    position_tolerance: float = 1.0e-5
    rule: str = "split"
    particles: bool = True
    wall: bool = True
    model: str = "impulse"
    stiffness: float = 0.0
    max_overlap: float = 0.01
    approach_speed: float = 0.0
    tangential_stiffness: float = 2.0 / 7.0
    tangential_damping: float = 1.0
    substep_fraction: float = 0.05
    neighbour_skin: float = 0.2

    @property
    def restitution_law(self) -> RestitutionLaw:
        """The restitution law resolved once (``law = "constant"``: v_star = inf, e_min = e)."""
        return RestitutionLaw.resolve(self.law, self.restitution, self.restitution_min, self.v_star)


#: the integrators (``solver/integrators`` maps each name to its class)
#: how the near-field pair sum is evaluated (docs/model.md §2.6)
NEAR_FIELD_METHODS = ("direct", "tree", "auto")
METHODS = ("adaptive-phi", "fixed-phi", "euler", "verlet", "boris", "respa")
#: the contact models (``solver/contacts`` maps each to its class)
CONTACT_MODELS = ("impulse", "soft")


@dataclass(frozen=True, kw_only=True)
class Integrator:
    """Time stepping [docs/model.md §4, 5].

    ``method``: ``adaptive-phi`` (the paper's implicit phi-rule with fixed-point
    iteration and step control; the default), ``fixed-phi`` (same rule, step dt0),
    ``euler`` (explicit, step dt0), ``verlet`` (velocity Verlet, needs B = 0),
    ``boris`` (symmetric kick-rotate-drift-rotate-kick, exact |v_perp| for B).
    ``impulse_entry``: ``split`` (impulsive part streams, load part enters like a
    force, docs/model.md §4) or ``paper`` (eq. 4.2: the whole impulse as a velocity jump).
    ``step_law``: ``consistent`` (exponents 1/(p(K-1)), growth <= ``growth_max``,
    a rejection shrinks by at least ``reject_shrink``) or ``paper`` (exponents
    1/(pK), 1/(pK_d) as printed). ``predictor``: ``explicit`` (first guess from the
    start forces) or ``none`` (r^L, the paper's). ``field_edge``: ``frozen``
    (which particles are inside the E region is decided at the predicted end
    position, once per attempt) or ``iterate`` (re-decided every iteration).
    ``tol`` (TOL), ``k_desired`` (K_d), ``p``: the step control; ``max_iterations``:
    the cap for fixed-step iteration; ``dt_min``, ``max_rejections``: failure guards.
    ``respa`` (soft contacts): outer steps of at most ``outer_dt`` (s) and of at most
    ``outer_displacement`` radii of travel for the fastest particle; the contacts, q E
    and the rotation about B in sub-steps (docs/model.md §10). An outer kick of a slow force
    F is a velocity jump F dt / (2m) that resting contacts must absorb: at the 2.5e-3 s of
    dt_max the near field kicked deposits (and the verification spring slid a pair that
    static friction must hold), at 1e-4 s it did not.
    ``step_limits`` (adaptive-phi, docs/model.md §10): physical limits on top of the
    controller that act only where they matter: every closing contact moves at most
    ``closing_displacement`` radii relative to its partner per step, and a friction stop
    is resolved by the steps the coarse-step warning asks for (for the method's order;
    fewer for a slide so short that its distance error stays below ``slide_tolerance``
    radii); a step past a limit is retried below it.
    Off (``false``) in the named settings ``paper-literal`` and ``no-step-limits``.
    ``resolution_steps``: a friction stop or gyration turn resolved by fewer steps
    than this triggers the coarse-step warning.
    """

    method: str = "adaptive-phi"
    phi: float = 0.5
    dt0: float = 1.0e-3
    dt_max: float = 2.5e-3
    dt_min: float = 1.0e-9
    tol: float = 1.0e-3
    k_desired: int = 6
    p: float = 2.0
    max_iterations: int = 50
    max_rejections: int = 40
    growth_max: float = 2.0
    reject_shrink: float = 0.5
    impulse_entry: str = "split"
    step_law: str = "consistent"
    predictor: str = "explicit"
    field_edge: str = "frozen"
    resolution_steps: int = 20
    outer_displacement: float = 0.1
    outer_dt: float = 1.0e-4
    step_limits: bool = True
    closing_displacement: float = 0.1
    slide_tolerance: float = 1.0e-3


@dataclass(frozen=True, kw_only=True)
class Output:
    """What a run records.

    ``d_tar`` (m): target radius of the deposition fraction [docs/model.md §6]; default
    twice the droplet radius (``particles.sphere_radius``) for an RSA droplet, else
    twice the largest initial distance from the centroid. ``snapshot_every``:
    accepted steps between snapshots (0: none). ``trace``: particle indices whose
    (t, r, v) are recorded every accepted step. ``ledger_every``: accepted steps
    between energy-ledger entries.
    """

    d_tar: float | None = None
    snapshot_every: int = 0
    trace: tuple[int, ...] = ()
    ledger_every: int = 20


@dataclass(frozen=True, kw_only=True)
class Budget:
    """Limits after which a run stops with status ``timeout`` (0: no limit)."""

    wall_time: float = 0.0
    max_steps: int = 0


ANALYSES = ("none", "sliding", "spring-pair", "gyration", "head-on", "impact")


@dataclass(frozen=True, kw_only=True)
class Scene:
    """One simulation: particles, switched-on terms, integrator, duration, output."""

    name: str = "scene"
    description: str = ""
    duration: float = 1.0
    seed: int = 0
    analysis: str = "none"
    particles: Particles = dc_field(default_factory=Particles)
    near_field: NearField | None = None
    spring: Spring | None = None
    field: Field | None = None
    wall: Wall | None = None
    contact: Contact | None = None
    integrator: Integrator = dc_field(default_factory=Integrator)
    output: Output = dc_field(default_factory=Output)
    budget: Budget = dc_field(default_factory=Budget)

    def to_dict(self) -> dict:
        from .toml import scene_to_dict

        return scene_to_dict(self)

    def to_toml(self) -> str:
        from .toml import scene_to_toml

        return scene_to_toml(self)

    def replace(self, **overrides: Any) -> Scene:
        """A copy with dotted-path overrides, validated (``replace(**{"field.E": [1,0,0]})``)."""
        from .toml import apply_overrides, scene_from_dict

        return scene_from_dict(apply_overrides(self.to_dict(), overrides))

    @property
    def terms(self) -> tuple[str, ...]:
        """Names of the physics terms this scene switches on (``solver.terms.TERMS``)."""
        from ..terms import active_terms

        return tuple(term.name for term in active_terms(self))


TABLES: dict[str, type] = {
    "particles": Particles,
    "near_field": NearField,
    "spring": Spring,
    "field": Field,
    "wall": Wall,
    "contact": Contact,
    "integrator": Integrator,
    "output": Output,
    "budget": Budget,
}
OPTIONAL_TABLES = ("near_field", "spring", "field", "wall", "contact")
TOP_KEYS = ("name", "description", "duration", "seed", "analysis")
_TOP_DEFAULTS: dict[str, Any] = {"name": "", "description": "", "duration": 1.0, "seed": 0, "analysis": ""}

#: the unit of every scene key, "table.key" (top-level keys by name), for ``python -m solver
#: keys``: SI; "1" dimensionless, "radii" a fraction of the (smaller) particle radius, ""
#: not a quantity (names, choices, switches, counts, indices). tests/test_keys.py checks
#: that every field of the dataclasses above has an entry and every entry a field.
UNITS: dict[str, str] = {
    "name": "", "description": "", "duration": "s", "seed": "", "analysis": "",
    "particles.generator": "", "particles.count": "", "particles.radius": "m",
    "particles.density": "kg/m^3", "particles.charge": "C", "particles.velocity": "m/s",
    "particles.center": "m", "particles.sphere_radius": "m", "particles.max_attempts": "",
    "particles.positions": "m", "particles.velocities": "m/s", "particles.radii": "m",
    "particles.charges": "C",
    "near_field.alpha1": "N m^beta1", "near_field.beta1": "1", "near_field.alpha2": "N m^beta2",
    "near_field.beta2": "1", "near_field.augment_alpha": "N m^-augment_beta",
    "near_field.augment_beta": "1", "near_field.augment_delta": "1 (of a_i + a_j)",
    "near_field.method": "", "near_field.theta": "1 (node radius / distance)",
    "near_field.direct_within": "radii", "near_field.leaf_size": "particles",
    "spring.pairs": "", "spring.stiffness": "N/m", "spring.rest_length": "m",
    "field.E": "N/C", "field.B": "T", "field.E_from_x": "m",
    "wall.x": "m", "wall.facing": "", "wall.penalty_stiffness": "N/m^penalty_exponent",
    "wall.penalty_exponent": "1", "wall.window": "m",
    "contact.restitution": "1", "contact.restitution_min": "1", "contact.v_star": "m/s",
    "contact.law": "", "contact.friction_static": "1", "contact.friction_dynamic": "1",
    "contact.gamma": "1 (of the step)", "contact.skin": "radii", "contact.slop": "radii",
    "contact.bias": "1 (of the overlap per step)", "contact.solver": "", "contact.max_passes": "",
    "contact.max_passes_load": "", "contact.pass_tolerance": "1 (relative)", "contact.relaxation": "1",
    "contact.position_tolerance": "radii per step", "contact.rule": "", "contact.particles": "",
    "contact.wall": "", "contact.model": "", "contact.stiffness": "N/m", "contact.max_overlap": "radii",
    "contact.approach_speed": "m/s", "contact.tangential_stiffness": "1 (of k_n)",
    "contact.tangential_damping": "1 (of c_n)", "contact.substep_fraction": "1 (of the contact time)",
    "contact.neighbour_skin": "radii",
    "integrator.method": "", "integrator.phi": "1", "integrator.dt0": "s", "integrator.dt_max": "s",
    "integrator.dt_min": "s", "integrator.tol": "1", "integrator.k_desired": "iterations",
    "integrator.p": "1", "integrator.max_iterations": "", "integrator.max_rejections": "",
    "integrator.growth_max": "1", "integrator.reject_shrink": "1", "integrator.impulse_entry": "",
    "integrator.step_law": "", "integrator.predictor": "", "integrator.field_edge": "",
    "integrator.resolution_steps": "steps", "integrator.outer_displacement": "radii",
    "integrator.outer_dt": "s", "integrator.step_limits": "", "integrator.closing_displacement": "radii",
    "integrator.slide_tolerance": "radii",
    "output.d_tar": "m", "output.snapshot_every": "steps", "output.trace": "",
    "output.ledger_every": "steps",
    "budget.wall_time": "s", "budget.max_steps": "steps",
}  # fmt: skip
