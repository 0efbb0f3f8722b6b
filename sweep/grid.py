"""Sweep files: a base scene and a grid of state points with stable ids.

A sweep file (TOML)::

    [sweep]
    name = "paper-quick"
    base = "cluster-impact"     # a preset name or a scene file (relative to this file)
    replicas = 2                # seeds base_seed, base_seed + 1, ... (or: seeds = [1, 7])
    E_direction = [1, 0, 0]     # a plain number on the E axis is a magnitude along this
    B_direction = [0, 1, 0]
    point_wall_time = 0         # s per point, 0: none (status "timeout" past it)
    point_max_steps = 0

    [overrides]                 # scene values for every point (dotted keys)
    duration = 0.2
    "particles.count" = 200

    [grid]                      # Cartesian product of the axes
    E = [0, 10, 1000]           # or vectors [[0, 0, 0], [1000, 0, 0]]
    B = [0]
    restitution = [0.2, {e0 = 0.5, e_min = 0.2, v_star = 10}]
    "contact.friction_dynamic" = [0.1]   # any other scene key by its dotted path

or, instead of ``[grid]``, an explicit list of points: ``[[points]]`` tables with the
same keys. The ``restitution`` axis sets the whole restitution law (docs/model.md §3): a plain
number e is a constant coefficient (``contact.law = "constant"``), a table sets e0, e_min
and v_star of the velocity-dependent law (sweeping e0 alone changes nothing above 6 m/s).

Every point's id is a hash of its resolved scene (base, overrides, axis values, seed), so
the same point is recognised across runs and files; the definition's fingerprint covers the
resolved base scene, the points and the per-point budgets.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from solver.scene import Scene, SceneError, apply_overrides, particle_count, read_scene_dict, scene_from_dict


class SweepError(ValueError):
    """An invalid sweep file: one line naming the key, the value and what is allowed."""


#: the most points one sweep may have (grid size x replicas): a typo such as
#: ``replicas = 1_000_000_000`` is refused at once instead of exhausting memory
MAX_POINTS = 100_000
#: seeds are stored as int64 (and numpy's generator takes any integer >= 0)
MAX_SEED = 2**63 - 1


SWEEP_KEYS = (
    "name",
    "base",
    "replicas",
    "seeds",
    "E_direction",
    "B_direction",
    "point_wall_time",
    "point_max_steps",
    "description",
)
TOP_TABLES = ("sweep", "overrides", "grid", "points")


def _fail(key: str, value: Any, allowed: str) -> SweepError:
    shown = repr(value)
    if len(shown) > 60:
        shown = shown[:57] + "..."
    return SweepError(f"sweep key '{key}' = {shown}: {allowed}")


@dataclass(frozen=True)
class Point:
    """One state point: its stable id, its position in the sweep, its scene overrides."""

    id: str
    index: int
    seed: int
    replica: int
    params: dict  # the axis values as given, resolved (E/B vectors, restitution law)
    overrides: dict  # dotted scene keys -> values, applied on top of the base

    def scene(self, base: dict) -> Scene:
        return scene_from_dict(apply_overrides(base, self.overrides))


@dataclass(frozen=True)
class Sweep:
    name: str
    text: str
    base_dict: dict
    points: tuple[Point, ...]
    axes: tuple[str, ...]
    point_wall_time: float
    point_max_steps: int
    fingerprint: str

    def cost_estimate(self, point: Point) -> float:
        """A relative cost: particles x duration, more for stronger fields (the deposit stays)."""
        data = apply_overrides(self.base_dict, point.overrides)
        count = (
            data.get("particles", {}).get("count", 0)
            or len(data.get("particles", {}).get("positions", []))
            or 1
        )
        duration = float(data.get("duration", 1.0))
        e = data.get("field", {}).get("E", [0, 0, 0]) if data.get("field") else [0, 0, 0]
        strength = math.log10(1.0 + math.sqrt(sum(float(v) ** 2 for v in e)))
        return count * duration * (1.0 + strength)


def check_base_scene(sweep: Sweep) -> None:
    """Refuse a base scene whose particles cannot be placed (RSA), before anything runs.

    :func:`load_sweep` validates the base scene's values but does not pack it; ``python
    -m sweep run`` and ``python -m sweep submit`` both call this first. Raises
    :class:`SweepError` ``base scene: <why>``.
    """
    from solver.state import initial_state

    try:
        initial_state(scene_from_dict(sweep.base_dict))
    except SceneError as exc:
        raise SweepError(f"base scene: {exc}") from None


def _vector(key: str, value: Any) -> list[float]:
    if (
        isinstance(value, (list, tuple))
        and len(value) == 3
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        try:
            out = [float(v) for v in value]
        except OverflowError:
            out = [math.inf]
        if all(math.isfinite(v) for v in out):
            return out
        raise _fail(key, value, "expected a list of 3 finite numbers")
    raise _fail(key, value, "expected a list of 3 numbers")


def _real(key: str, value: Any, allow_inf: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(key, value, "expected a number")
    try:
        out = float(value)
    except OverflowError:
        out = math.inf
    if math.isnan(out) or (math.isinf(out) and not allow_inf):
        raise _fail(key, value, "expected a finite number")
    return out


def _field_value(key: str, value: Any, direction: list[float]) -> list[float]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        magnitude = _real(key, value)
        norm = math.sqrt(sum(d * d for d in direction))
        out = [magnitude * d / norm for d in direction]
        if not all(math.isfinite(v) for v in out):
            raise _fail(key, value, "expected a finite magnitude")
        return out
    return _vector(key, value)


def _restitution(key: str, value: Any) -> dict:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if not 0.0 <= value <= 1.0:
            raise _fail(key, value, "a constant coefficient must be in [0, 1]")
        return {"law": "constant", "e0": float(value), "e_min": float(value), "v_star": math.inf}
    if isinstance(value, dict):
        unknown = set(value) - {"e0", "e_min", "v_star"}
        if unknown or "e0" not in value:
            raise _fail(key, value, "a table {e0 = .., e_min = .., v_star = ..} (e0 required)")
        out = {
            "law": "velocity",
            "e0": _real(f"{key}.e0", value["e0"]),
            "e_min": _real(f"{key}.e_min", value.get("e_min", 0.0)),
            "v_star": _real(f"{key}.v_star", value.get("v_star", 10.0), allow_inf=True),
        }
        for name in ("e0", "e_min"):
            if not 0.0 <= out[name] <= 1.0:
                raise _fail(f"{key}.{name}", out[name], "allowed: [0, 1]")
        if not out["v_star"] > 0.0:
            raise _fail(f"{key}.v_star", out["v_star"], "allowed: > 0")
        return out
    raise _fail(key, value, "a number (constant e) or a table {e0, e_min, v_star}")


def _resolve(axis: str, value: Any, directions: dict, where: str = "grid") -> tuple[Any, dict]:
    """(resolved parameter, scene overrides) of one axis value."""
    if axis == "E":
        vec = _field_value(f"{where}.E", value, directions["E"])
        return vec, {"field.E": vec}
    if axis == "B":
        vec = _field_value(f"{where}.B", value, directions["B"])
        return vec, {"field.B": vec}
    if axis == "restitution":
        law = _restitution(f"{where}.restitution", value)
        return law, {
            "contact.law": law["law"],
            "contact.restitution": law["e0"],
            "contact.restitution_min": law["e_min"],
            "contact.v_star": law["v_star"],
        }
    if axis in ("seed", "replicas"):
        raise _fail(f"{where}.{axis}", value, "seeds come from sweep.replicas or sweep.seeds")
    return value, {axis: value}


def axis_keys(axis: str) -> tuple[str, ...]:
    """The scene keys (dotted paths) one axis sets."""
    if axis == "E":
        return ("field.E",)
    if axis == "B":
        return ("field.B",)
    if axis == "restitution":
        return ("contact.law", "contact.restitution", "contact.restitution_min", "contact.v_star")
    return (axis,)


def _overlap(a: str, b: str) -> bool:
    """Whether two dotted scene keys set the same value (equal, or one a table of the other)."""
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _check_conflicts(sources: list[tuple[str, str]]) -> None:
    """Refuse two sources (axes, overrides, sweep settings) that set the same scene key:
    the rows would record one value and the run use the other."""
    for k, (name_a, key_a) in enumerate(sources):
        for name_b, key_b in sources[k + 1 :]:
            if name_a != name_b and _overlap(key_a, key_b):
                shared = key_a if len(key_a) >= len(key_b) else key_b
                raise SweepError(
                    f"sweep keys '{name_a}' and '{name_b}' both set the scene key '{shared}', "
                    f"so the rows would record a value the run does not use; allowed: each "
                    f"scene key set by one axis, override or sweep setting"
                )


def _read_base(base: str, base_path: str) -> dict:
    """The base scene's tables, with a one-line error naming the file for any problem."""
    try:
        return read_scene_dict(base_path)
    except SceneError as exc:
        raise SweepError(f"sweep key 'sweep.base' = {base!r}: {exc}") from None
    except IsADirectoryError:
        raise _fail(
            "sweep.base", base, f"'{base_path}' is a directory; allowed: a preset name or a scene file (TOML)"
        ) from None
    except UnicodeDecodeError as exc:
        raise _fail(
            "sweep.base",
            base,
            f"scene file '{base_path}' is not UTF-8 text (invalid byte at "
            f"offset {exc.start}); allowed: a TOML scene file",
        ) from None
    except OSError as exc:
        raise _fail("sweep.base", base, f"cannot read '{base_path}' ({exc.strerror or exc})") from None


def _count_check(what: str, count: int) -> None:
    if count > MAX_POINTS:
        raise SweepError(
            f"sweep file: {what}: {count} points; allowed: at most {MAX_POINTS} points "
            f"per sweep (split it into several sweeps)"
        )


def _memory_check(key: str, count: int) -> None:
    from solver.health import memory_problem

    problem = memory_problem(count, key=key)
    if problem:
        raise SweepError(problem.replace("scene key", "sweep key", 1))


def _canonical(value: Any) -> Any:
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return float(repr(value))
    if isinstance(value, dict):
        return {k: _canonical(v) for k, v in sorted(value.items())}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    return value


def point_id(scene: Scene) -> str:
    """16 hex digits of the SHA-256 of the point's resolved scene (seed included, the
    cosmetic name and description left out): the same physics gets the same id."""
    data = scene.to_dict()
    data.pop("name", None)
    data.pop("description", None)
    text = json.dumps(_canonical(data), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_sweep(path: str | Path) -> Sweep:
    path = Path(path)
    if path.is_dir():
        raise SweepError(f"sweep file '{path}': is a directory; expected a sweep file (TOML)")
    if not path.is_file():
        raise SweepError(f"sweep file '{path}': no such file")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SweepError(f"sweep file '{path}': cannot read it ({exc.strerror or exc})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SweepError(
            f"sweep file '{path}': not UTF-8 text (invalid byte 0x{raw[exc.start]:02x} at "
            f"offset {exc.start}); expected a sweep file (TOML)"
        ) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SweepError(f"sweep file '{path}': invalid TOML: {exc}") from None
    try:
        return parse_sweep(data, text, base_dir=path.parent)
    except SweepError as exc:
        message = str(exc).removeprefix("sweep file: ")
        raise SweepError(f"sweep file '{path}': {message}") from None


def parse_sweep(data: dict, text: str = "", base_dir: Path | None = None) -> Sweep:
    """Validate a sweep definition and resolve its points (nothing is run)."""
    for key in data:
        if key not in TOP_TABLES:
            raise _fail(key, data[key], "unknown table; allowed: " + ", ".join(TOP_TABLES))
    head = data.get("sweep")
    if not isinstance(head, dict):
        raise SweepError('sweep file: missing the [sweep] table (with at least base = "<preset or file>")')
    for key in head:
        if key not in SWEEP_KEYS:
            raise _fail(f"sweep.{key}", head[key], "unknown key; allowed: " + ", ".join(SWEEP_KEYS))
    for key in ("name", "description"):
        if key in head and not isinstance(head[key], str):
            raise _fail(f"sweep.{key}", head[key], "expected a string")
    base = head.get("base")
    if not isinstance(base, str) or not base.strip():
        raise _fail("sweep.base", base, "a preset name or a scene file path")
    base_path = base
    if base_dir is not None and base and (base_dir / base).exists():
        base_path = str(base_dir / base)
    base_dict = _read_base(base, base_path)
    overrides = data.get("overrides", {})
    if not isinstance(overrides, dict):
        raise _fail("overrides", overrides, "a table of dotted scene keys")
    try:
        base_dict = apply_overrides(base_dict, dict(overrides))
        base_scene = scene_from_dict(base_dict)
    except SceneError as exc:
        raise SweepError(f"base scene: {exc}") from None
    _memory_check(
        "overrides.particles.count" if "particles.count" in overrides else "particles.count",
        particle_count(base_scene),
    )

    directions = {}
    for name, default in (("E", [1.0, 0.0, 0.0]), ("B", [0.0, 1.0, 0.0])):
        vec = _vector(f"sweep.{name}_direction", head.get(f"{name}_direction", default))
        if not any(vec):
            raise _fail(f"sweep.{name}_direction", vec, "a non-zero direction")
        directions[name] = vec
    if "seeds" in head and "replicas" in head:
        raise _fail("sweep.seeds", head["seeds"], "give either seeds or replicas, not both")
    if "seeds" in head:
        seeds = head["seeds"]
        if (
            not isinstance(seeds, list)
            or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)
        ):
            raise _fail("sweep.seeds", seeds, "a non-empty list of integers >= 0")
        for s in seeds:
            if s > MAX_SEED:
                raise _fail("sweep.seeds", s, f"allowed: integers from 0 to 2^63 - 1 = {MAX_SEED}")
        if len(set(seeds)) != len(seeds):
            raise _fail("sweep.seeds", seeds, "seeds must be distinct")
        _count_check("sweep.seeds", len(seeds))
    else:
        replicas = head.get("replicas", 1)
        if isinstance(replicas, bool) or not isinstance(replicas, int) or replicas < 1:
            raise _fail("sweep.replicas", replicas, "an integer >= 1")
        _count_check(f"sweep.replicas = {replicas}", replicas)
        if base_scene.seed + replicas - 1 > MAX_SEED:
            raise _fail(
                "seed", base_scene.seed, f"the base seed + replicas - 1 must be at most 2^63 - 1 = {MAX_SEED}"
            )
        seeds = [base_scene.seed + k for k in range(replicas)]
    wall = head.get("point_wall_time", 0)
    steps = head.get("point_max_steps", 0)
    if (
        isinstance(wall, bool)
        or not isinstance(wall, (int, float))
        or not wall >= 0
        or not math.isfinite(wall)
    ):
        raise _fail("sweep.point_wall_time", wall, "finite seconds >= 0 (0: no limit)")
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 0:
        raise _fail("sweep.point_max_steps", steps, "an integer >= 0 (0: no limit)")

    if ("grid" in data) == ("points" in data):
        raise SweepError("sweep file: give exactly one of [grid] (Cartesian product) or [[points]] (a list)")
    combos: list[dict] = []
    if "grid" in data:
        grid = data["grid"]
        if not isinstance(grid, dict) or not grid:
            raise _fail("grid", grid, "at least one axis, e.g. E = [0, 1000]")
        axes = tuple(grid)
        for axis, values in grid.items():
            if not isinstance(values, list) or not values:
                raise _fail(f"grid.{axis}", values, "a non-empty list of values")
        _count_check("the [grid] axes times the seeds", math.prod(len(v) for v in grid.values()) * len(seeds))
        for values in itertools.product(*(grid[a] for a in axes)):
            combos.append(dict(zip(axes, values, strict=True)))
    else:
        points = data["points"]
        if not isinstance(points, list) or not points or not all(isinstance(p, dict) for p in points):
            raise _fail("points", points, "a non-empty list of [[points]] tables")
        _count_check("the [[points]] times the seeds", len(points) * len(seeds))
        axes = tuple(dict.fromkeys(k for p in points for k in p))
        combos = [dict(p) for p in points]

    where = "grid" if "grid" in data else "points"
    sources = [(f"{where}.{axis}", key) for axis in axes for key in axis_keys(axis)]
    sources += [(f"overrides.{key}", key) for key in overrides]
    if wall:
        sources.append(("sweep.point_wall_time", "budget.wall_time"))
    if steps:
        sources.append(("sweep.point_max_steps", "budget.max_steps"))
    if "seeds" in head:
        sources.append(("sweep.seeds", "seed"))
    _check_conflicts(sources)

    for axis in axes:
        if axis in ("E", "B", "restitution", "seed", "replicas"):
            continue
        sample = next(c[axis] for c in combos if axis in c)
        try:
            scene_from_dict(apply_overrides(base_dict, {axis: sample}))
        except SceneError as exc:
            if "unknown" not in str(exc):
                continue  # a bad value is reported with the whole point below
            where = "grid" if "grid" in data else "points"
            raise SweepError(
                f"sweep key '{where}.{axis}': unknown axis; an axis is E, B, "
                f"restitution or a scene key by its dotted path ({exc})"
            ) from None

    resolved: list[Point] = []
    seen: dict[str, int] = {}
    largest = (particle_count(base_scene), "")
    for combo in combos:
        params, scene_over = {}, {}
        for axis, value in combo.items():
            param, over = _resolve(axis, value, directions, where)
            params[axis] = param
            scene_over.update(over)
        if wall:
            scene_over["budget.wall_time"] = float(wall)
        if steps:
            scene_over["budget.max_steps"] = int(steps)
        for replica, seed in enumerate(seeds):
            over = {**scene_over, "seed": seed}
            try:
                scene = scene_from_dict(apply_overrides(base_dict, over))
            except SceneError as exc:
                raise SweepError(f"point {params}: {exc}") from None
            largest = max(largest, (particle_count(scene), str(params)))
            pid = point_id(scene)
            if pid in seen:
                raise SweepError(f"sweep file: point {params} (seed {seed}) appears twice")
            seen[pid] = len(resolved)
            resolved.append(
                Point(id=pid, index=len(resolved), seed=seed, replica=replica, params=params, overrides=over)
            )
    if largest[1]:
        _memory_check(f"{where}.particles.count", largest[0])
    definition = {
        "base": base_scene.to_dict(),
        "points": [p.id for p in resolved],
        "wall": wall,
        "steps": steps,
    }
    fingerprint = hashlib.sha256(json.dumps(_canonical(definition), sort_keys=True).encode()).hexdigest()
    return Sweep(
        name=str(head.get("name", "sweep")),
        text=text,
        base_dict=base_dict,
        points=tuple(resolved),
        axes=axes,
        point_wall_time=float(wall),
        point_max_steps=int(steps),
        fingerprint=fingerprint,
    )
