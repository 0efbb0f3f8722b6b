"""Every scene key with its type, default, unit and allowed values (``python -m solver keys``).

Generated, so it cannot drift: the keys, types and defaults from the dataclasses of
:mod:`solver.scene.tables`, the units from its ``UNITS``, and the allowed values from the
checks :func:`solver.scene.validate.validate` itself makes (its ``_check_range``,
``_choice`` and ``_fail`` calls, read from its source).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import re
from dataclasses import dataclass

from . import tables, validate
from .tables import OPTIONAL_TABLES, TABLES, TOP_KEYS, UNITS, Scene

_TYPES = {
    "str": "string",
    "int": "integer",
    "float": "number",
    "bool": "true/false",
    "Vector": "[x, y, z]",
    "tuple[Vector, ...]": "list of [x, y, z]",
    "tuple[float, ...]": "list of numbers",
    "tuple[int, ...]": "list of integers",
    "tuple[tuple[int, int], ...]": "list of [i, j]",
    "float | None": "number (optional)",
}
#: prefixes of the ``_fail`` messages of validate() that state an allowed value
_RULES = ("allowed", "must", "at least", "two distinct", "indices in", "a finite", "expected a finite")


@dataclass(frozen=True)
class Key:
    key: str
    type: str
    default: str
    unit: str
    allowed: str


def _default(value) -> str:
    from .toml import _toml_value

    if value is None:
        return "(unset)"
    if isinstance(value, tuple):
        value = [list(v) if isinstance(v, tuple) else v for v in value]
    try:
        return _toml_value(value)
    except TypeError:
        return repr(value)


def _text(node: ast.AST, env: dict) -> str | None:
    """A string literal or f-string of validate()'s source; loop variables from ``env``."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        out = []
        for part in node.values:
            if isinstance(part, ast.Constant):
                out.append(str(part.value))
            elif isinstance(part.value, ast.Name) and part.value.id in env:
                out.append(env[part.value.id])
            else:
                out.append(f"\0{ast.unparse(part.value)}\0")  # a value known only at run time
        return "".join(out)
    return None


def _number(node: ast.AST) -> float | None:
    try:
        value = ast.literal_eval(node)
    except ValueError:
        return None
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _rule(call: ast.Call, env: dict) -> tuple[str, str] | None:
    name = getattr(call.func, "id", "")
    if name not in ("_check_range", "_choice", "_fail") or not call.args:
        return None
    key = _text(call.args[0], env)
    if key is None:
        return None
    key = re.sub(r"\[\0[^\0]*\0\]", "", key)
    if "\0" in key:
        return None
    if name == "_choice":
        node = call.args[2]
        if isinstance(node, ast.Name):
            choices = getattr(tables, node.id)
        else:
            choices = ast.literal_eval(node)
        return key, ", ".join(f'"{c}"' for c in choices)
    if name == "_check_range":
        args = [_number(a) for a in call.args[2:4]]
        low, high = (args + [None, None])[:2]
        opts = {k.arg: ast.literal_eval(k.value) for k in call.keywords}
        low = opts.get("low", low)
        high = opts.get("high", high)
        parts = []
        if low is not None:
            parts.append(f"> {low:g}" if opts.get("low_open") else f">= {low:g}")
        if high is not None:
            parts.append(f"< {high:g}" if opts.get("high_open") else f"<= {high:g}")
        return (key, " and ".join(parts)) if parts else None
    message = _text(call.args[2], env) if len(call.args) > 2 else None
    if not message or not message.startswith(_RULES):
        return None
    message = re.sub(r" = \0[^\0]*\0", "", message.removeprefix("allowed: "))
    message = re.sub(r"\0([^\0]*)\0", lambda m: m.group(1).replace(" ", "").upper(), message)
    return key, message


def _walk(nodes, env: dict, out: dict) -> None:
    for node in nodes:
        if (
            isinstance(node, ast.For)
            and isinstance(node.target, ast.Name)
            and isinstance(node.iter, ast.Tuple)
        ):
            values = [e.value for e in node.iter.elts if isinstance(e, ast.Constant)]
            for value in values:
                _walk(node.body, {**env, node.target.id: str(value)}, out)
            continue
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Call):
                rule = _rule(child, env)
                if rule:
                    rules = out.setdefault(rule[0], [])
                    if rule[1] not in rules:
                        rules.append(rule[1])
            _walk([child], env, out)


def allowed_values() -> dict[str, str]:
    """What validate() allows for each key it checks ("table.key" -> text)."""
    tree = ast.parse(inspect.getsource(validate))
    out: dict[str, list[str]] = {}
    _walk(tree.body, {}, out)
    return {key: "; ".join(rules) for key, rules in out.items()}


def scene_keys() -> list[Key]:
    """Every key of a scene file, top-level keys first, then table by table."""
    allowed = allowed_values()
    hints = {f.name: f for f in dataclasses.fields(Scene)}
    rows = []

    def row(key: str, f: dataclasses.Field) -> Key:
        kind = str(f.type)
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        return Key(key, _TYPES.get(kind, kind), _default(default), UNITS.get(key, "?"), allowed.get(key, ""))

    for name in TOP_KEYS:
        rows.append(row(name, hints[name]))
    for table, cls in TABLES.items():
        for f in dataclasses.fields(cls):
            rows.append(row(f"{table}.{f.name}", f))
    return rows


def format_keys(width: int = 100) -> str:
    """The listing of ``python -m solver keys``: one block per table, one line per key."""
    rows = scene_keys()
    kw = max(len(r.key) for r in rows)
    tw = max(len(r.type) for r in rows)
    dw = min(max(len(r.default) for r in rows), 18)
    uw = max(len(r.unit) for r in rows)
    lines = [
        "Scene keys (TOML; --set table.key=value). Units SI; '1' dimensionless, 'radii' a fraction "
        "of the particle radius.",
        f"Optional tables (omit the table: the term is off): {', '.join(OPTIONAL_TABLES)}.",
        "",
        f"{'key':{kw}}  {'type':{tw}}  {'default':{dw}}  {'unit':{uw}}  allowed",
    ]
    table = None
    for r in rows:
        t = r.key.split(".")[0] if "." in r.key else None
        if t != table:
            table = t
            lines.append("")
            lines.append(f"[{t}]" if t else "(top level)")
        default = r.default if len(r.default) <= dw else r.default[: dw - 3] + "..."
        lines.append(f"{r.key:{kw}}  {r.type:{tw}}  {default:{dw}}  {r.unit:{uw}}  {r.allowed}".rstrip())
    return "\n".join(lines)
