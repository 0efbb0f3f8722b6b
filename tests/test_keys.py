"""``python -m solver keys`` (solver/scene/keys.py): every field of the scene dataclasses is
listed with its type, default, unit and the range validate() enforces, so the listing cannot
drift from the definitions."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import pytest

from solver.scene import SceneError, load_scene
from solver.scene.keys import allowed_values, format_keys, scene_keys
from solver.scene.tables import TABLES, TOP_KEYS, UNITS

ROOT = Path(__file__).resolve().parents[1]
ALL_KEYS = [*TOP_KEYS, *(f"{t}.{f.name}" for t, cls in TABLES.items() for f in dataclasses.fields(cls))]


def test_every_dataclass_field_is_listed_once_with_its_unit():
    keys = [k.key for k in scene_keys()]
    assert keys == ALL_KEYS
    assert set(UNITS) == set(ALL_KEYS), "UNITS in solver/scene/tables.py: one entry per scene key"
    text = format_keys()
    lines = {line.split()[0]: line for line in text.splitlines() if line and line.split()[0] in ALL_KEYS}
    assert set(lines) == set(ALL_KEYS)
    for row in scene_keys():
        assert row.unit == UNITS[row.key] and row.default and row.type


def test_defaults_types_units_and_ranges():
    rows = {k.key: k for k in scene_keys()}
    assert rows["contact.restitution"].allowed == ">= 0 and <= 1"
    assert rows["contact.relaxation"].allowed == "> 0 and < 2"
    assert rows["integrator.method"].allowed.startswith('"adaptive-phi", "fixed-phi"')
    assert rows["near_field.alpha2"].allowed == ">= 0"  # checked in a loop over keys
    assert rows["particles.radii"].allowed == "> 0"  # checked per entry
    assert "-1" in rows["wall.facing"].allowed
    assert "must not exceed contact.friction_static" in rows["contact.friction_dynamic"].allowed
    assert (rows["field.E"].type, rows["field.E"].default, rows["field.E"].unit) == (
        "[x, y, z]",
        "[0.0, 0.0, 0.0]",
        "N/C",
    )
    assert rows["integrator.dt_max"].default == "0.0025" and rows["integrator.dt_max"].unit == "s"
    assert rows["output.d_tar"].default == "(unset)"


@pytest.mark.parametrize("key", sorted(k for k, v in allowed_values().items() if v.startswith((">", "<"))))
def test_each_listed_lower_bound_is_the_one_validate_enforces(key):
    """A value just past the listed lower bound is refused naming the key (the range is real)."""
    text = allowed_values()[key].split(";")[0].split(" and ")[0]
    op, low = text.split()
    low = float(low)
    bad = low if op == ">" else low - 1
    base = load_scene("cluster-impact").to_dict()
    table, _, name = key.rpartition(".")
    if key == "particles.radii":
        return  # only with the list generator
    value = int(bad) if isinstance((base.get(table, {}) if table else base).get(name), int) else bad
    overrides = {key: value}
    if table == "spring":
        overrides["spring.pairs"] = [[0, 1]]
    with pytest.raises(SceneError, match=key.replace(".", r"\.")):
        load_scene("cluster-impact", overrides)


def test_cli_keys():
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    proc = subprocess.run(
        [sys.executable, "-m", "solver", "keys"], capture_output=True, text=True, env=env, timeout=60
    )
    assert proc.returncode == 0 and proc.stdout.strip() == format_keys().strip()
