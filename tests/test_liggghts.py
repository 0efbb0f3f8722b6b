"""Soft contacts against LIGGGHTS 3.8 (verify/cases/liggghts.py, verify/liggghts_bench.py).

Without LIGGGHTS: the parameter mapping (k_n, k_t, c_n of pairs and wall from LIGGGHTS's own
formulas), the input script, the dump parser and the scene-to-LIGGGHTS set-up. With it
(skipped with the reason where ``liggghts`` is not installed): binary impacts, a resting
sphere, sliding, and the small ensemble of the CI (200 particles, 0.1 s, 8 seeds, e = 0.5
and 0.2) within two combined standard errors; about a minute.
"""

import math

import numpy as np
import pytest

from solver.laws import soft
from solver.state import initial_state
from verify import liggghts_bench as lg
from verify.cases import liggghts as case
from verify.common import scene

A = 0.05
MASS = 2000.0 * 4.0 / 3.0 * math.pi * A**3
K = soft.stiffness_for_overlap(MASS / 2, 50.0, 0.05 * A)  # 2.09e8 N/m
T_C = math.pi * math.sqrt(MASS / 2 / K)

needs_liggghts = pytest.mark.skipif(lg.executable() is None, reason=str(lg.unavailable_reason()))


# ---------------------------------------------------------------- no LIGGGHTS needed


@pytest.mark.parametrize("e", [0.9, 0.5, 0.3])
def test_unclipped_restitution_gives_the_clipped_damping_ratio(e):
    zeta = soft.damping_ratio(e)
    e_prime = lg.unclipped_restitution_for(zeta)
    assert soft.unclipped_damping_ratio(e_prime) == pytest.approx(zeta, rel=1e-12)
    assert e_prime < e  # the clip ends the contact early: LIGGGHTS's e' is below the e it gives


@pytest.mark.parametrize("e, model", [(0.5, "hooke"), (0.5, "hooke/stiffness"), (0.2, "hooke/stiffness")])
def test_liggghts_parameters_give_our_stiffness_and_damping(e, model):
    zeta = soft.damping_ratio(e)
    mat = lg.hooke_materials(K, zeta, A, MASS, 0.2, model=model)
    for name, m_eff in (("pair", MASS / 2), ("wall", MASS)):
        c = mat.check()[name]
        assert c["k_n"] == pytest.approx(K, rel=1e-12)
        assert c["k_t"] == pytest.approx(2 / 7 * K, rel=1e-9)
        assert c["c_n"] == pytest.approx(2 * zeta * math.sqrt(K * m_eff), rel=1e-12)
        assert c["c_t"] == c["c_n"]


def test_default_model_falls_back_where_liggghts_refuses_its_restitution():
    assert lg.hooke_materials(K, soft.damping_ratio(0.5), A, MASS, 0.2).model == "hooke"
    # e = 0.2 needs e' = 0.0345 < 0.05, which LIGGGHTS's sanity check refuses
    assert lg.unclipped_restitution_for(soft.damping_ratio(0.2)) < 0.05
    assert lg.hooke_materials(K, soft.damping_ratio(0.2), A, MASS, 0.2).model == "hooke/stiffness"
    with pytest.raises(ValueError, match=">= 1"):
        lg.unclipped_restitution_for(1.2)


def test_input_script_freezes_rotation_clips_and_puts_the_field_in_a_region():
    sc = scene("cluster-impact", {**case.soft_settings(0.5, True), "seed": 3})
    s = case.liggghts_setup(sc)
    text = lg.input_script(s, "out.dump")
    assert "fix integr all nve\n" in text and "nve/sphere" not in text
    pair = "pair_style gran model hooke tangential history tangential_damping off limitForce on ktToKnUser on"
    assert pair in text
    assert "primitive type 2 xplane 6.0 tangential_damping off limitForce on" in text
    assert "region field block 5.0 INF INF INF INF INF units box" in text
    assert "fix field all addforce 1000.0 0.0 0.0 region field" in text
    assert text.count("create_atoms 1 single") == 200
    assert text.count("\nrun ") == 2  # one run, then run 0 for the dump (no chunks: see input_script)
    # the same initial state as ours; the step is half our sub-step while the particles arrive
    assert np.array_equal(s.positions, initial_state(sc).R.T)
    k_default = soft.stiffness_for_overlap(MASS / 2, 50.0, 0.1 * A)  # the preset's 10 % at 50 m/s
    assert s.materials.k_n == pytest.approx(k_default, rel=1e-12)
    t_c = math.pi * math.sqrt(MASS / 2 / k_default)
    assert s.dt == pytest.approx(case.LIGGGHTS_STEP * min(t_c / 40, 0.025 * 0.2 * A / 50.0), rel=1e-12)
    assert s.steps == round(0.1 / s.dt)


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("near_field.alpha1", 0.5, "near field"),
        ("contact.law", "velocity", "constant restitution"),
        ("contact.friction_static", 0.3, "mu_s = mu_d"),
    ],
)
def test_setup_refuses_what_liggghts_cannot_compare(key, value, message):
    with pytest.raises(ValueError, match=message):
        case.liggghts_setup(scene("cluster-impact", {**case.soft_settings(0.5, True), key: value}))


def test_parse_dump_sorts_by_id_and_keeps_the_last_snapshot(tmp_path):
    head = "ITEM: TIMESTEP\n{t}\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS mm mm mm\n0 1\n0 1\n0 1\n"
    body = "ITEM: ATOMS id x y z vx vy vz\n2 {a} 0 0 0 0 0\n1 5.95 0.1 -0.2 1e-300 2 3\n"
    path = tmp_path / "d.dump"
    path.write_text(head.format(t=0) + body.format(a=9.0) + head.format(t=5) + body.format(a=5.85))
    ids, P, V = lg.parse_dump(path)
    assert ids.tolist() == [1, 2]
    assert P[:, 0].tolist() == [5.95, 5.85]
    assert V[0].tolist() == [1e-300, 2.0, 3.0]


def test_lattice_deposit_has_about_six_contacts_per_particle():
    P = lg.lattice_deposit(10, A, 6.0)
    assert P.shape == (1000, 3) and P[:, 0].max() == pytest.approx(6.0 - A)
    # across touching by construction (squeezed 1e-5 radii); along x they touch once loaded
    assert lg.contacts_per_particle(P, A, 6.0) == pytest.approx(4.6)
    P[:, 0] = 6.0 - A + 1e-8 - (6.0 - A - P[:, 0]) * (1 - 1e-6)  # pressed on the wall and along x
    assert lg.contacts_per_particle(P, A, 6.0) == pytest.approx(5.5)


# ---------------------------------------------------------------- with LIGGGHTS


@needs_liggghts
@pytest.mark.parametrize("e", [0.5, 0.2])
@pytest.mark.parametrize("kind", ["pair", "wall"])
def test_binary_restitution_of_both_codes(e, kind):
    # t_c/160: ours within 1e-3 (second order), LIGGGHTS's mean over arrival phases within 1 %
    # (first order: 4 % low at t_c/40 for e = 0.2)
    b = case.binary(e, kind, 10.0, 1 / 160, phases=4)
    assert b["ours"] == pytest.approx(e, rel=1e-3)
    assert b["liggghts_mean"] == pytest.approx(e, rel=1e-2)
    assert b["liggghts_max"] - b["liggghts_min"] < 0.03 * e


@needs_liggghts
def test_hooke_and_hooke_stiffness_give_the_same_impact():
    zeta = soft.damping_ratio(0.5)
    h = T_C / 40
    out = []
    for model in ("hooke", "hooke/stiffness"):
        mat = lg.hooke_materials(K, zeta, A, MASS, 0.2, model=model)
        P = np.array([[6.0 - A - 10 * 5.3 * h, 0, 0]])
        s = lg.Setup(P, np.array([[10.0, 0, 0]]), A, 2000.0, mat, h, 200)
        out.append(lg.run(s).velocities[0, 0])
    assert out[0] == pytest.approx(out[1], rel=1e-12)
    assert -out[0] / 10.0 == pytest.approx(0.5, rel=0.03)


@needs_liggghts
def test_resting_sphere_overlaps_the_wall_by_the_load_over_k_n():
    mat = lg.hooke_materials(K, soft.damping_ratio(0.5), A, MASS, 0.2)
    s = lg.Setup(
        np.array([[6.0 - A, 0, 0]]),
        np.zeros((1, 3)),
        A,
        2000.0,
        mat,
        T_C / 20,
        4000,
        force=(1000.0, 0.0, 0.0),
        x_from=5.0,
    )
    x = lg.run(s).positions[0, 0]
    assert (x - (6.0 - A)) == pytest.approx(1000.0 / K, rel=1e-6)


@needs_liggghts
def test_sliding_distance_in_both_codes_and_liggghts_unlimited_tangential_dashpot():
    sl = case.sliding(0.0)
    assert sl["ours"] == pytest.approx(sl["exact"], rel=5e-3)
    assert sl["liggghts"] == pytest.approx(sl["exact"], rel=5e-3)
    # with c_t = c_n LIGGGHTS's first-step dashpot (-gamma_t v_t, unlimited) shortens the slide
    # beyond the 0.5 % both codes meet without it (measured 1.4 % and 2 %+ in two runs)
    sl = case.sliding(1.0)
    assert sl["ours"] == pytest.approx(sl["exact"], rel=5e-3)
    assert sl["liggghts"] < 0.995 * sl["exact"]


@needs_liggghts
@pytest.mark.parametrize("e", [0.5, 0.2])
def test_small_ensemble_agrees_with_liggghts(e):
    ens = case.ensemble(e, True, case.SEEDS)
    assert len(ens["ours"]) == len(ens["liggghts"]) == 8
    assert all(r["status"] == "done" for r in ens["ours"])
    cmp_ = case.compare(ens)
    assert cmp_["score"] <= 1.0, (cmp_["worst"], cmp_["per_figure"][cmp_["worst"]])
