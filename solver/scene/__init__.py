"""Scenes: everything one simulation needs, as frozen, validated objects.

A physics term is switched on by the presence of its table: a scene without
``[near_field]`` computes no pair forces, without ``[field]`` no Lorentz force, without
``[wall]`` no wall, without ``[contact]`` no contacts. What is off is never called
(``solver/terms.py`` is the one registry of terms, ``solver/forces.py`` sums them).

* ``tables``: the dataclasses (``Scene``, ``Particles``, ``Contact``, ...), units in
  their docstrings;
* ``validate``: every value against its allowed range;
* ``toml``: TOML in and out, ``--set`` overrides, presets and named settings.

Every invalid value raises :class:`SceneError` with a one-line message naming the key,
the value and what is allowed.
"""

from .checks import SceneError, Vector
from .tables import (
    ANALYSES,
    OPTIONAL_TABLES,
    TABLES,
    TOP_KEYS,
    Budget,
    Contact,
    Field,
    Integrator,
    NearField,
    Output,
    Particles,
    Scene,
    Spring,
    Wall,
)
from .toml import (
    PRESET_DIR,
    SETTINGS_DIR,
    apply_overrides,
    load_scene,
    load_setting,
    parse_value,
    preset_names,
    read_scene_dict,
    scene_from_dict,
    scene_from_toml,
    scene_to_dict,
    scene_to_toml,
    setting_names,
)
from .validate import particle_count, validate

__all__ = [
    "ANALYSES",
    "OPTIONAL_TABLES",
    "PRESET_DIR",
    "SETTINGS_DIR",
    "TABLES",
    "TOP_KEYS",
    "Budget",
    "Contact",
    "Field",
    "Integrator",
    "NearField",
    "Output",
    "Particles",
    "Scene",
    "SceneError",
    "Spring",
    "Vector",
    "Wall",
    "apply_overrides",
    "load_scene",
    "load_setting",
    "parse_value",
    "particle_count",
    "preset_names",
    "read_scene_dict",
    "scene_from_dict",
    "scene_from_toml",
    "scene_to_dict",
    "scene_to_toml",
    "setting_names",
    "validate",
]
