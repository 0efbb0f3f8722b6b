"""Scenes: presets, TOML round trip, overrides, validation, RSA packing (solver/scene.py, state.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from solver.scene import (
    Field,
    Scene,
    SceneError,
    Wall,
    load_scene,
    preset_names,
    scene_from_toml,
)
from solver.state import initial_state, random_sequential_addition

EXPECTED_PRESETS = {"cluster-impact", "gyration", "head-on", "sliding", "spring-pair", "stack", "wall-impact"}


# ----------------------------------------------------------------------------- presets


def test_preset_names_include_the_model_scenes():
    names = preset_names()
    assert EXPECTED_PRESETS <= set(names)
    assert names == sorted(names)


@pytest.mark.parametrize("name", preset_names())
def test_preset_loads_and_round_trips(name):
    scene = load_scene(name)
    assert isinstance(scene, Scene)
    assert scene.name == name
    text = scene.to_toml()
    again = scene_from_toml(text)
    assert again == scene
    # and the text is stable (a second trip writes the same TOML)
    assert again.to_toml() == text


def test_reference_preset_values():
    # docs/model.md §7: 1000 spheres a = 0.05 in R = 1 at (4, 0, 0), v = (50, 0, 0),
    # E from x = 5, wall at 6 facing -x
    s = load_scene("cluster-impact")
    p = s.particles
    assert (p.count, p.radius, p.sphere_radius, p.center, p.velocity) == (
        1000,
        0.05,
        1.0,
        (4.0, 0.0, 0.0),
        (50.0, 0.0, 0.0),
    )
    assert (p.density, p.charge) == (2000.0, 1.0)
    assert s.field.E_from_x == 5.0 and s.wall.x == 6.0 and s.wall.facing == -1
    nf = s.near_field
    assert (nf.alpha1, nf.beta1, nf.alpha2, nf.beta2) == (0.5, 1.0, 0.25, 2.0)
    c = s.contact
    assert (c.restitution, c.restitution_min, c.v_star, c.friction_static, c.friction_dynamic) == (
        0.5,
        0.2,
        10.0,
        0.2,
        0.1,
    )
    g = s.integrator
    assert (g.phi, g.dt0, g.dt_max, g.tol, g.k_desired) == (0.5, 0.001, 0.0025, 0.001, 6)


def test_round_trip_with_infinite_v_star_and_switched_off_tables():
    # the constant restitution law: v_star = inf must survive the TOML text
    scene = load_scene(
        "head-on",
        {
            "contact.v_star": math.inf,
            "contact.law": "constant",
            "description": 'quote " and back\\slash, tab\there',
        },
    )
    assert scene.contact.v_star == math.inf
    again = scene_from_toml(scene.to_toml())
    assert again == scene
    assert again.field is None and again.wall is None and again.near_field is None


def test_round_trip_description_with_control_characters():
    scene = load_scene("head-on", {"description": "line one\r\nline two"})
    assert scene_from_toml(scene.to_toml()) == scene


def test_load_scene_from_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(load_scene("sliding").to_toml())
    assert load_scene(path) == load_scene("sliding")
    assert load_scene(str(path), {"duration": 0.5}).duration == 0.5


# ----------------------------------------------------------------------------- overrides


def test_overrides_list_form():
    s = load_scene("cluster-impact", ["field.E=[1000,0,0]", "duration=0.2"])
    assert s.field.E == (1000.0, 0.0, 0.0)
    assert all(isinstance(v, float) for v in s.field.E)
    assert s.duration == 0.2
    # a value that differs from the preset's, so the override demonstrably applies
    s = load_scene("cluster-impact", ["field.E=[2500,0,-1]", "particles.count=50", 'contact.law="constant"'])
    assert s.field.E == (2500.0, 0.0, -1.0)
    assert s.particles.count == 50
    assert s.contact.law == "constant"
    # untouched values stay
    assert s.field.E_from_x == 5.0 and s.wall.x == 6.0


def test_overrides_dict_form():
    s = load_scene("cluster-impact", {"field.E": [0, 0, 7], "duration": 0.05, "particles.count": 10})
    assert s.field.E == (0.0, 0.0, 7.0)
    assert s.duration == 0.05
    assert s.particles.count == 10


def test_override_switches_absent_table_on():
    base = load_scene("head-on")
    assert base.field is None and base.wall is None
    s = load_scene("head-on", {"field.B": [0, 0, 1]})
    assert s.field == Field(B=(0.0, 0.0, 1.0))
    assert "magnetic" in s.terms and "electric" not in s.terms
    s = load_scene("head-on", ["wall.x=1.5"])
    assert s.wall == Wall(x=1.5)
    assert "wall_penalty" in s.terms and "wall_contact" in s.terms


def test_replace_validates():
    s = load_scene("head-on")
    assert s.replace(**{"contact.gamma": 0.005}).contact.gamma == 0.005
    with pytest.raises(SceneError):
        s.replace(**{"contact.gamma": 0.5})


# ----------------------------------------------------------------------------- validation


def assert_one_line(exc: SceneError, *parts: str) -> str:
    msg = str(exc)
    assert "\n" not in msg
    for part in parts:
        assert part in msg, (part, msg)
    return msg


BAD = [
    # (preset, overrides, key named, value as shown)
    ("head-on", {"bogus": 1}, "bogus", "1"),
    ("head-on", {"contact.bogus": 3}, "contact.bogus", "3"),
    ("head-on", ["integrator.bogus=true"], "integrator.bogus", "True"),
    ("head-on", {"duration": "soon"}, "duration", "'soon'"),
    ("cluster-impact", {"particles.count": 2.5}, "particles.count", "2.5"),
    ("head-on", {"contact.particles": 1}, "contact.particles", "1"),
    ("head-on", {"field.E": [1, 2]}, "field.E", "[1, 2]"),
    ("head-on", {"particles.radius": -0.05}, "particles.radius", "-0.05"),
    ("head-on", {"particles.radii": [0.05, -0.01]}, "particles.radii[1]", "-0.01"),
    ("head-on", {"contact.restitution": 1.5}, "contact.restitution", "1.5"),
    ("head-on", {"contact.restitution": -0.1}, "contact.restitution", "-0.1"),
    ("head-on", {"contact.restitution_min": 1.2}, "contact.restitution_min", "1.2"),
    ("sliding", {"contact.friction_dynamic": 0.3}, "contact.friction_dynamic", "0.3"),
    ("head-on", {"integrator.phi": 1.5}, "integrator.phi", "1.5"),
    ("head-on", {"integrator.phi": -0.5}, "integrator.phi", "-0.5"),
    ("head-on", {"integrator.tol": 0}, "integrator.tol", "0.0"),
    ("head-on", {"integrator.tol": -1e-3}, "integrator.tol", "-0.001"),
    ("head-on", {"contact.gamma": 0.02}, "contact.gamma", "0.02"),
    ("head-on", {"contact.gamma": 0.0}, "contact.gamma", "0.0"),
    ("gyration", {"integrator.method": "verlet"}, "integrator.method", "'verlet'"),
    ("head-on", {"integrator.method": "rk4"}, "integrator.method", "'rk4'"),
    ("head-on", {"duration": math.nan}, "duration", "nan"),
    ("head-on", {"foo.bar": 1}, "foo.bar", "1"),
    ("head-on", {"output.trace": [5]}, "output.trace", "[5]"),
]


@pytest.mark.parametrize("preset, overrides, key, shown", BAD, ids=[b[2] + "=" + b[3] for b in BAD])
def test_invalid_values_raise_one_line_scene_error(preset, overrides, key, shown):
    with pytest.raises(SceneError) as info:
        load_scene(preset, overrides)
    assert_one_line(info.value, f"'{key}'", shown)


def test_verlet_without_b_is_allowed():
    # the B != 0 check must not refuse Verlet where there is no magnetic field
    s = load_scene("gyration", {"integrator.method": "verlet", "field.B": [0, 0, 0]})
    assert s.integrator.method == "verlet"


def test_friction_equal_is_allowed():
    s = load_scene("sliding", {"contact.friction_dynamic": 0.2})  # mu_d = mu_s: allowed
    assert s.contact.friction_dynamic == s.contact.friction_static == 0.2


def test_malformed_override_and_unknown_preset():
    with pytest.raises(SceneError) as info:
        load_scene("head-on", ["duration"])
    assert_one_line(info.value, "duration")
    with pytest.raises(SceneError) as info:
        load_scene("no-such-preset")
    assert_one_line(info.value, "no-such-preset")


def test_bad_toml_text_is_a_scene_error():
    with pytest.raises(SceneError) as info:
        scene_from_toml("duration = = 1")
    assert_one_line(info.value, "invalid TOML")


def test_overlapping_explicit_positions():
    # centres 0.05 apart, radii 0.05 each: distance 0.05 < 0.1
    scene = load_scene("head-on", {"particles.positions": [[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]]})
    with pytest.raises(SceneError) as info:
        initial_state(scene)
    assert_one_line(info.value, "'particles.positions'", "0 and 1", "overlap")
    # exactly touching (distance 0.1 = 2a) is allowed
    touching = load_scene("head-on", {"particles.positions": [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]]})
    assert initial_state(touching).count == 2


def test_rsa_that_cannot_be_placed():
    # 2000 spheres of radius 0.2 have 2000 * 0.008 = 16 times the volume of the unit sphere
    scene = load_scene(
        "cluster-impact", {"particles.count": 2000, "particles.radius": 0.2, "particles.max_attempts": 5000}
    )
    with pytest.raises(SceneError) as info:
        initial_state(scene)
    assert_one_line(info.value, "'particles.count'", "2000", "max_attempts")


@pytest.mark.parametrize("key", ["particles.radius", "particles.density", "particles.charge"])
def test_infinite_particle_values_are_refused(key):
    with pytest.raises(SceneError):
        load_scene("sliding", {key: math.inf})


# ----------------------------------------------------------------------------- RSA packing


@pytest.fixture(scope="module")
def packings():
    kw = dict(count=300, radius=0.05, sphere_radius=1.0, center=(4.0, 0.0, 0.0), max_attempts=1_000_000)
    return (
        random_sequential_addition(seed=1, **kw),
        random_sequential_addition(seed=1, **kw),
        random_sequential_addition(seed=2, **kw),
    )


def test_rsa_is_seeded(packings):
    a, b, c = packings
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_rsa_no_overlap_inside_sphere(packings):
    for p in packings:
        assert p.shape == (300, 3)
        d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
        d[np.diag_indices(300)] = np.inf
        assert d.min() >= 2 * 0.05 * (1.0 - 1e-12)  # no two centres closer than 2a
        # every sphere fully inside: |r - c| + a <= R
        assert (np.linalg.norm(p - np.array([4.0, 0.0, 0.0]), axis=1) + 0.05).max() <= 1.0 + 1e-12
        # and the droplet is filled, not clumped at the centre: some centre beyond 0.8 R
        assert np.linalg.norm(p - np.array([4.0, 0.0, 0.0]), axis=1).max() > 0.8


def test_initial_state_uses_scene_seed():
    a = initial_state(load_scene("cluster-impact", {"particles.count": 50, "seed": 3}))
    b = initial_state(load_scene("cluster-impact", {"particles.count": 50, "seed": 3}))
    c = initial_state(load_scene("cluster-impact", {"particles.count": 50, "seed": 4}))
    np.testing.assert_array_equal(a.R, b.R)
    assert not np.allclose(a.R, c.R)
    assert a.R.shape == (3, 50)
    # all move with the preset's (50, 0, 0); m = 2000 * 4/3 pi 0.05^3 = 0.3333 pi = 1.0471975511965976
    np.testing.assert_array_equal(a.V, np.tile([[50.0], [0.0], [0.0]], (1, 50)))
    np.testing.assert_allclose(a.mass, 1.0471975511965976, rtol=1e-14)
