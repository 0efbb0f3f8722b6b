"""Scenes: everything one simulation needs, as frozen, validated objects.

A scene is written as TOML (see ``solver/presets/*.toml``) and loaded with
:func:`load_scene`; ``--set key.path=value`` overrides are applied to the TOML
tables before validation (:func:`apply_overrides`). A physics term is switched on
by the presence of its table: a scene without ``[near_field]`` computes no pair
forces, without ``[field]`` no Lorentz force, without ``[wall]`` no wall, without
``[contact]`` no impulses. What is off is never called (``solver/assemble.py``).

Units are SI: m, s, kg, C, N/C (E), T (B), N/m^beta (penalty stiffness).

Every invalid value raises :class:`SceneError` with a one-line message naming the
key, the value and what is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, fields
from dataclasses import field as dc_field
from pathlib import Path
from typing import Any

PRESET_DIR = Path(__file__).parent / "presets"

Vector = tuple[float, float, float]


class SceneError(ValueError):
    """An invalid scene: the message names the key, the value and what is allowed."""


# --------------------------------------------------------------------------- checks


def _fail(key: str, value: Any, allowed: str) -> SceneError:
    shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return SceneError(f"scene key '{key}' = {shown}: {allowed}")


def _number(key: str, value: Any, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(key, value, "expected a number")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise _fail(key, value, "expected a finite number")
    return value


def _integer(key: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(key, value, "expected an integer")
    return int(value)


def _vector(key: str, value: Any) -> Vector:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise _fail(key, value, "expected a list of 3 numbers, e.g. [1000, 0, 0]")
    out = tuple(_number(f"{key}[{k}]", v) for k, v in enumerate(value))
    if not all(math.isfinite(v) for v in out):
        raise _fail(key, value, "expected finite numbers")
    return out  # type: ignore[return-value]


def _check_range(key: str, value: float, low: float | None = None, high: float | None = None,
                 low_open: bool = False, high_open: bool = False) -> None:
    bad = False
    if low is not None:
        bad |= value <= low if low_open else value < low
    if high is not None:
        bad |= value >= high if high_open else value > high
    if bad:
        lo = "" if low is None else (f"> {low:g}" if low_open else f">= {low:g}")
        hi = "" if high is None else (f"< {high:g}" if high_open else f"<= {high:g}")
        raise _fail(key, value, "allowed: " + " and ".join(s for s in (lo, hi) if s))


def _choice(key: str, value: Any, choices: tuple[str, ...]) -> str:
    if value not in choices:
        raise _fail(key, value, "allowed: " + ", ".join(repr(c) for c in choices))
    return value


# --------------------------------------------------------------------------- tables


@dataclass(frozen=True, kw_only=True)
class Particles:
    """Initial particles [MODEL.md 1, 7].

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
    """Empirical near-field pair law [MODEL.md 2]: (alpha1 d^-beta1 - alpha2 d^-beta2) n_ij.

    The optional short-range augmentation alpha_a d^beta_a n_ij for
    d <= (a_i + a_j) delta_a is off unless ``augment_alpha`` is non-zero.
    """

    alpha1: float = 0.5
    beta1: float = 1.0
    alpha2: float = 0.25
    beta2: float = 2.0
    augment_alpha: float = 0.0
    augment_beta: float = 1.0
    augment_delta: float = 1.0


@dataclass(frozen=True, kw_only=True)
class Spring:
    """Linear springs k (d - L0) n_ij between listed pairs [MODEL.md 2, 8.2].

    ``rest_length`` (m) defaults to each pair's starting distance.
    """

    pairs: tuple[tuple[int, int], ...] = ()
    stiffness: float = 1.0
    rest_length: float | None = None


@dataclass(frozen=True, kw_only=True)
class Field:
    """Static external fields [MODEL.md 2]: F = q (E + v x B).

    E (N/C) acts where x >= ``E_from_x`` (m; omit for everywhere), B (T) everywhere.
    """

    E: Vector = (0.0, 0.0, 0.0)
    B: Vector = (0.0, 0.0, 0.0)
    E_from_x: float | None = None


@dataclass(frozen=True, kw_only=True)
class Wall:
    """The substrate: the plane x = ``x``, with the domain on the side ``facing``.

    ``facing = -1``: the domain is x < wall.x (the reference scene: wall at x = 6
    facing -x). Penalty [MODEL.md 2]: K delta^beta (N) for a penetration delta (m),
    a soft backstop; the contact impulses carry the loads. ``window`` (m): particles
    farther than window/2 from the target axis in y or z are removed [MODEL.md 6].
    """

    x: float = 6.0
    facing: int = -1
    penalty_stiffness: float = 1.0e8
    penalty_exponent: float = 2.0
    window: float = 10.0


@dataclass(frozen=True, kw_only=True)
class Contact:
    """Impulsive contacts [MODEL.md 3]: restitution, stick/slip friction, solver.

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


@dataclass(frozen=True, kw_only=True)
class Integrator:
    """Time stepping [MODEL.md 4, 5].

    ``method``: ``adaptive-phi`` (the paper's implicit phi-rule with fixed-point
    iteration and step control; the default), ``fixed-phi`` (same rule, step dt0),
    ``euler`` (explicit, step dt0), ``verlet`` (velocity Verlet, needs B = 0),
    ``boris`` (symmetric kick-rotate-drift-rotate-kick, exact |v_perp| for B).
    ``impulse_entry``: ``split`` (impulsive part streams, load part enters like a
    force, MODEL.md 4) or ``paper`` (eq. 4.2: the whole impulse as a velocity jump).
    ``step_law``: ``consistent`` (exponents 1/(p(K-1)), growth <= ``growth_max``,
    a rejection shrinks by at least ``reject_shrink``) or ``paper`` (exponents
    1/(pK), 1/(pK_d) as printed). ``predictor``: ``explicit`` (first guess from the
    start forces) or ``none`` (r^L, the paper's). ``field_edge``: ``frozen``
    (which particles are inside the E region is decided at the predicted end
    position, once per attempt) or ``iterate`` (re-decided every iteration).
    ``tol`` (TOL), ``k_desired`` (K_d), ``p``: the step control; ``max_iterations``:
    the cap for fixed-step iteration; ``dt_min``, ``max_rejections``: failure guards.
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


@dataclass(frozen=True, kw_only=True)
class Output:
    """What a run records.

    ``d_tar`` (m): target radius of the deposition fraction [MODEL.md 6]; default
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
        return scene_to_dict(self)

    def to_toml(self) -> str:
        return scene_to_toml(self)

    def replace(self, **overrides: Any) -> Scene:
        """A copy with dotted-path overrides, validated (``replace(**{"field.E": [1,0,0]})``)."""
        return scene_from_dict(apply_overrides(self.to_dict(), overrides))

    @property
    def terms(self) -> tuple[str, ...]:
        """Names of the physics terms this scene switches on."""
        on = []
        if self.near_field is not None:
            on.append("near_field")
        if self.spring is not None:
            on.append("spring")
        if self.field is not None:
            if any(self.field.E):
                on.append("electric")
            if any(self.field.B):
                on.append("magnetic")
        if self.wall is not None:
            on.append("wall_penalty")
            if self.contact is not None and self.contact.wall:
                on.append("wall_contact")
        if self.contact is not None and self.contact.particles:
            on.append("particle_contact")
        return tuple(on)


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
_TOP_DEFAULTS: dict[str, Any] = {"name": "", "description": "", "duration": 1.0, "seed": 0,
                                 "analysis": ""}


# --------------------------------------------------------------------------- parsing


def _convert(key: str, value: Any, default: Any, name: str) -> Any:
    """Convert a TOML value to the type of the dataclass field's default."""
    if name in ("positions", "velocities"):
        if not isinstance(value, (list, tuple)):
            raise _fail(key, value, "expected a list of [x, y, z] lists")
        return tuple(_vector(f"{key}[{k}]", v) for k, v in enumerate(value))
    if name in ("radii", "charges"):
        if not isinstance(value, (list, tuple)):
            raise _fail(key, value, "expected a list of numbers")
        return tuple(_number(f"{key}[{k}]", v) for k, v in enumerate(value))
    if name == "pairs":
        if not isinstance(value, (list, tuple)) or not all(
            isinstance(p, (list, tuple)) and len(p) == 2 for p in value
        ):
            raise _fail(key, value, "expected a list of [i, j] index pairs")
        return tuple((_integer(key, p[0]), _integer(key, p[1])) for p in value)
    if name == "trace":
        if not isinstance(value, (list, tuple)):
            raise _fail(key, value, "expected a list of particle indices")
        return tuple(_integer(key, v) for v in value)
    if name in ("rest_length", "d_tar", "E_from_x"):
        return None if value is None else _number(key, value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise _fail(key, value, "expected true or false")
        return value
    if isinstance(default, tuple):
        return _vector(key, value)
    if isinstance(default, int):
        return _integer(key, value)
    if isinstance(default, float):
        return _number(key, value, allow_inf=name == "v_star")
    if isinstance(default, str):
        if not isinstance(value, str):
            raise _fail(key, value, "expected a string")
        return value
    raise _fail(key, value, "unsupported value")  # pragma: no cover


def _build(cls: type, table: Any, prefix: str):
    if not isinstance(table, dict):
        raise _fail(prefix, table, "expected a table")
    known = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, value in table.items():
        if key not in known:
            raise _fail(f"{prefix}.{key}", value, "unknown key; allowed: " + ", ".join(known))
        f = known[key]
        default = f.default if f.default is not dataclasses.MISSING else None
        kwargs[key] = _convert(f"{prefix}.{key}", value, default, key)
    return cls(**kwargs)


def scene_from_dict(data: dict) -> Scene:
    """Build and validate a :class:`Scene` from nested TOML-like tables."""
    if not isinstance(data, dict):
        raise SceneError(f"a scene must be a table of keys, got {type(data).__name__}")
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in TABLES:
            if key in OPTIONAL_TABLES and value is None:
                continue
            kwargs[key] = _build(TABLES[key], value, key)
        elif key in TOP_KEYS:
            kwargs[key] = _convert(key, value, _TOP_DEFAULTS[key], key)
        else:
            raise _fail(key, value, "unknown key; allowed: " + ", ".join(TOP_KEYS + tuple(TABLES)))
    scene = Scene(**kwargs)
    validate(scene)
    return scene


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
            raise _fail("particles.sphere_radius", p.sphere_radius,
                        f"must be at least particles.radius = {p.radius:g}")
        for key in ("positions", "velocities", "radii", "charges"):
            if getattr(p, key):
                raise _fail(f"particles.{key}", getattr(p, key),
                            "only allowed with particles.generator = 'list'")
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
            raise _fail("contact.friction_dynamic", c.friction_dynamic,
                        f"must not exceed contact.friction_static = {c.friction_static:g}")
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

    g = scene.integrator
    _choice("integrator.method", g.method, ("adaptive-phi", "fixed-phi", "euler", "verlet", "boris"))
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
        raise _fail("integrator.method", g.method,
                    "velocity Verlet needs B = 0 (Lorentz force is velocity dependent); use 'boris'")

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


# --------------------------------------------------------------------------- TOML io


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def scene_to_dict(scene: Scene) -> dict:
    """Nested tables; ``None`` values and switched-off tables are left out."""
    out: dict[str, Any] = {}
    for key in TOP_KEYS:
        out[key] = getattr(scene, key)
    for key in TABLES:
        table = getattr(scene, key)
        if table is None:
            continue
        out[key] = {f.name: _plain(getattr(table, f.name)) for f in fields(table)
                    if getattr(table, f.name) is not None}
        if key == "particles" and table.generator == "rsa-sphere":
            for k in ("positions", "velocities", "radii", "charges"):
                out[key].pop(k)
    return out


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        out = []
        for ch in value:
            if ch == "\\" or ch == '"':
                out.append("\\" + ch)
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                out.append(f"\\u{ord(ch):04x}")
            else:
                out.append(ch)
        return '"' + "".join(out) + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def scene_to_toml(scene: Scene) -> str:
    """The scene as TOML text that :func:`load_scene` reads back to an equal scene."""
    data = scene_to_dict(scene)
    lines = [f"{k} = {_toml_value(data[k])}" for k in TOP_KEYS]
    for key in TABLES:
        if key in data:
            lines.append(f"\n[{key}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in data[key].items()]
    return "\n".join(lines) + "\n"


def parse_value(text: str) -> Any:
    """A ``--set`` value: TOML syntax (numbers, [lists], true, "strings"), else a bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_overrides(data: dict, overrides: dict[str, Any] | list[str]) -> dict:
    """Apply dotted-path overrides to nested tables (a copy is returned).

    ``overrides`` is a mapping ``{"field.E": [1000, 0, 0]}`` or a list of
    ``"key.path=value"`` strings as given to ``--set``. Setting a key of a switched-off
    table (e.g. ``field.E`` on a scene without ``[field]``) switches the table on.
    """
    import copy

    data = copy.deepcopy(data)
    if isinstance(overrides, list):
        parsed = {}
        for item in overrides:
            if "=" not in item:
                raise SceneError(f"--set '{item}': expected key.path=value, e.g. field.E=[1000,0,0]")
            key, text = item.split("=", 1)
            parsed[key.strip()] = parse_value(text.strip())
        overrides = parsed
    for path, value in overrides.items():
        parts = path.split(".")
        if not all(parts):
            raise SceneError(f"override key '{path}': empty part in dotted path")
        node = data
        for k, part in enumerate(parts[:-1]):
            if part not in TABLES and k == 0:
                raise _fail(path, value, "unknown table; allowed: " + ", ".join(TABLES))
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
            if not isinstance(node, dict):
                raise _fail(path, value, f"'{'.'.join(parts[:k + 1])}' is not a table")
        node[parts[-1]] = value
    return data


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def read_scene_dict(source: str | Path) -> dict:
    """The TOML tables of a preset name or a scene file."""
    path = Path(source)
    if not path.suffix and not path.exists():
        candidate = PRESET_DIR / f"{source}.toml"
        if not candidate.exists():
            raise SceneError(f"scene '{source}': no such file or preset; presets: "
                             + ", ".join(preset_names()))
        path = candidate
    if not path.exists():
        raise SceneError(f"scene '{source}': no such file")
    try:
        return tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene file '{path}': invalid TOML: {exc}") from None


def load_scene(source: str | Path, overrides: dict[str, Any] | list[str] | None = None) -> Scene:
    """Load a preset (by name) or a TOML scene file, apply overrides, validate."""
    data = read_scene_dict(source)
    if overrides:
        data = apply_overrides(data, overrides)
    return scene_from_dict(data)


def scene_from_toml(text: str) -> Scene:
    try:
        return scene_from_dict(tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"scene text: invalid TOML: {exc}") from None
