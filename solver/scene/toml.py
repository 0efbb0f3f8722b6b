"""Scenes as TOML: parsing, writing, ``--set`` overrides, presets and named settings.

A scene is written as TOML (``solver/presets/*.toml``) and loaded with :func:`load_scene`;
``--set key.path=value`` overrides are applied to the TOML tables before validation
(:func:`apply_overrides`). A named setting (``solver/presets/settings/*.toml``, e.g.
``paper-literal``) is a set of such overrides kept as a file (:func:`load_setting`).
"""

from __future__ import annotations

import copy
import dataclasses
import math
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import Any

from .checks import SceneError, _fail, _integer, _number, _vector
from .tables import _TOP_DEFAULTS, OPTIONAL_TABLES, TABLES, TOP_KEYS, Scene
from .validate import validate

PRESET_DIR = Path(__file__).resolve().parent.parent / "presets"
SETTINGS_DIR = PRESET_DIR / "settings"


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
        out[key] = {
            f.name: _plain(getattr(table, f.name))
            for f in fields(table)
            if getattr(table, f.name) is not None
        }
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
                raise _fail(path, value, f"'{'.'.join(parts[: k + 1])}' is not a table")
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
            raise SceneError(
                f"scene '{source}': no such file or preset; presets: " + ", ".join(preset_names())
            )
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


def setting_names() -> list[str]:
    return sorted(p.stem for p in SETTINGS_DIR.glob("*.toml"))


def load_setting(name: str) -> dict[str, Any]:
    """A named setting as dotted overrides, e.g. ``load_setting("paper-literal")``.

    A setting file holds tables of scene keys (``[contact] rule = "paper"``); the result
    is ``{"contact.rule": "paper", ...}``, for :func:`load_scene` or ``Scene.replace``.
    """
    path = SETTINGS_DIR / f"{name}.toml"
    if not path.is_file():
        raise SceneError(f"setting '{name}': no such setting; allowed: " + ", ".join(setting_names()))
    data = tomllib.loads(path.read_text())
    out: dict[str, Any] = {}
    for table, values in data.items():
        if table not in TABLES or not isinstance(values, dict):
            raise SceneError(
                f"setting file '{path}': '{table}' is not a scene table; allowed: " + ", ".join(TABLES)
            )
        for key, value in values.items():
            out[f"{table}.{key}"] = value
    return out
