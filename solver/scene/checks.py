"""Checks shared by the scene's parser and validator: one-line errors naming the key,
the value and what is allowed."""

from __future__ import annotations

import math
from typing import Any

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


def _check_range(
    key: str,
    value: float,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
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
