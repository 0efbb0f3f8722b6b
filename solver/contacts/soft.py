"""Soft contacts with sub-stepping [docs/model.md §10] (``contact.model = "soft"``).

Regularised spheres: a linear spring-dashpot normal force, clipped at zero, whose damping
gives the restitution law's e at the contact's approach speed (frozen when it begins),
and Cundall-Strack friction with k_t = ``tangential_stiffness`` k_n; the wall the same
with the particle's mass. The stiffness is ``contact.stiffness`` or, when that is 0, the
one at which an undamped impact at the reference speed ``approach_speed`` reaches
``max_overlap`` radii between two reference spheres: k_n = m_eff (v_ref / delta_max)^2.

Resting loads, stacks and slides need no special rule: a load F rests at delta = F/k_n.
The wall penalty of the impulse model is off with soft contacts (the wall is a soft
contact itself).

The model advances the particles through the sub-steps of an outer step
(:meth:`SoftContacts.advance`): velocity Verlet with the contact forces, q E and the
rotation about B at a step dt_c = ``substep_fraction`` t_c, t_c = pi sqrt(m_eff / k_n)
the shortest contact (two reference spheres, undamped); the near field stays at the
outer step (``integrators/respa.py``). Candidate pairs come from a Verlet neighbour list
with a skin of ``neighbour_skin`` radii, rebuilt when a particle has moved 0.45 skin (and
the sub-step is capped so that no particle moves more than 2.5 % of the skin in one).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np

from ..kernels import detection as kd
from ..kernels import soft as ks
from ..kernels import substeps as kss
from ..laws import soft as laws
from ..scene import Scene
from ..state import State
from .base import ContactImpulses
from .memory import lookup


def reference_stiffness(scene: Scene) -> tuple[float, float, float]:
    """(k_n in N/m, the reference approach speed in m/s, the reference pair's m_eff in kg)."""
    c = scene.contact
    p = scene.particles
    a = min(p.radii) if p.radii else p.radius
    m = p.density * 4.0 / 3.0 * math.pi * a**3
    m_eff = 0.5 * m
    v_ref = c.approach_speed
    if v_ref <= 0.0:
        speeds = [math.sqrt(sum(x * x for x in v)) for v in (p.velocities or (p.velocity,))]
        v_ref = max(max(speeds), 1.0)
    k_n = c.stiffness if c.stiffness > 0.0 else laws.stiffness_for_overlap(m_eff, v_ref, c.max_overlap * a)
    return k_n, v_ref, m_eff


@functools.lru_cache(maxsize=16)
def zeta_table(e_low: float, e_high: float) -> np.ndarray:
    """The damping ratio of the clipped model (``laws.soft.damping_ratio``) sampled at 2049
    restitutions from e_low to e_high (one sample when they are equal). The bisections cost
    about 0.4 s, so a process that runs many scenes of one law (a study, a sweep rank)
    computes the table once; it is returned read-only."""
    samples = 1 if e_high <= e_low else 2049
    grid = np.linspace(e_low, e_high, samples)
    table = np.array([laws.damping_ratio(max(e, 1e-6)) for e in grid])
    table.flags.writeable = False
    return table


class SoftContacts:
    """The soft contact model; histories per neighbour pair and per wall contact."""

    impulsive = False

    def __init__(self, scene: Scene, state: State):
        c = scene.contact
        self.scene = scene
        self.law = c
        self.restitution = c.restitution_law
        self.pairs_on = c.particles
        self.wall = scene.wall if scene.wall is not None and c.wall else None
        self.k_n, self.v_ref, m_eff = reference_stiffness(scene)
        self.k_t = c.tangential_stiffness * self.k_n
        a = float(state.radius.min())
        self.skin = c.neighbour_skin * a
        self.contact_time = math.pi * math.sqrt(m_eff / self.k_n)
        self.substep = c.substep_fraction * self.contact_time
        self.detect_seconds = 0.0
        self.solve_seconds = 0.0
        self.rebuilds = 0
        self.substeps_done = 0
        self.stats = np.zeros(4)  # work, max pair overlap, max wall penetration, sub-steps
        field = scene.field
        self.E = tuple(field.E) if field is not None else (0.0, 0.0, 0.0)
        self.B = tuple(field.B) if field is not None else (0.0, 0.0, 0.0)
        self.x_from = field.E_from_x if field is not None and field.E_from_x is not None else -math.inf
        # the damping ratio over the law's range, sampled once (laws.soft.damping_ratio)
        rest = self.restitution
        self.e_low = min(rest.e_min, rest.e0) if not rest.constant else rest.e0
        self.e_high = max(rest.e0, rest.e_min)
        self.zeta_table = zeta_table(self.e_low, self.e_high)
        self.keys = np.zeros(0, np.int64)
        self._empty(state)
        self.rebuild(state)
        self.Fc = np.zeros_like(state.R)
        self._forces(state, 0.0)

    # ------------------------------------------------------------------ histories
    def _empty(self, state: State) -> None:
        n = state.count
        self.key_base = int(state.ids.max()) + 2 if n else 1
        self.pi = np.zeros(0, np.int64)
        self.pj = np.zeros(0, np.int64)
        self.p_active = np.zeros(0, np.int8)
        self.p_damping = np.zeros(0)
        self.p_xi = np.zeros((3, 0))
        self.p_sliding = np.zeros(0, np.int8)
        self.w_active = np.zeros(n, np.int8)
        self.w_damping = np.zeros(n)
        self.w_xi = np.zeros((3, n))
        self.w_sliding = np.zeros(n, np.int8)
        self.w_ids = state.ids.copy()

    def rebuild(self, state: State) -> None:
        """A new neighbour list (pairs closer than the skin), histories carried over by key."""
        t0 = time.perf_counter()
        self.R_build = state.R.copy()
        if self.pairs_on and state.count > 1:
            a_max = float(state.radius.max())
            a_min = float(state.radius.min())
            zeros = np.zeros_like(state.R)
            capacity = max(64, 16 * state.count)
            while True:
                out_i = np.zeros(capacity, np.int64)
                out_j = np.zeros(capacity, np.int64)
                found = kd.find_pair_candidates(
                    state.R,
                    zeros,
                    zeros,
                    state.radius,
                    0.0,
                    self.skin / a_min,
                    2.0 * a_max + self.skin * a_max / a_min,
                    out_i,
                    out_j,
                )
                if found <= capacity:
                    break
                capacity = 2 * found
            pi, pj = out_i[:found], out_j[:found]
            keys = state.ids[pi] * self.key_base + state.ids[pj]
            m = found
            active = np.zeros(m, np.int8)
            damping = np.zeros(m)
            xi = np.zeros((3, m))
            sliding = np.zeros(m, np.int8)
            if self.keys.size:
                order = np.argsort(self.keys, kind="stable")
                known, where = lookup(self.keys[order], keys)
                where = order[where]
                active[known] = self.p_active[where[known]]
                damping[known] = self.p_damping[where[known]]
                xi[:, known] = self.p_xi[:, where[known]]
                sliding[known] = self.p_sliding[where[known]]
            self.pi, self.pj, self.keys = pi.copy(), pj.copy(), keys
            self.p_active, self.p_damping, self.p_xi, self.p_sliding = active, damping, xi, sliding
        self.rebuilds += 1
        self.detect_seconds += time.perf_counter() - t0

    def reset(self, state: State) -> None:
        """Particles were removed: carry the wall histories over by id and rebuild."""
        keep = np.searchsorted(self.w_ids, state.ids)
        self.w_active = self.w_active[keep].copy()
        self.w_damping = self.w_damping[keep].copy()
        self.w_xi = np.ascontiguousarray(self.w_xi[:, keep])
        self.w_sliding = self.w_sliding[keep].copy()
        self.w_ids = state.ids.copy()
        self.rebuild(state)
        self.Fc = np.zeros_like(state.R)
        self._forces(state, 0.0)

    def _wall_args(self):
        w = self.wall
        return (w is not None, w.x if w is not None else 0.0, float(w.facing) if w is not None else -1.0)

    def _contact_args(self) -> tuple:
        """The arguments the force kernel and the sub-step kernel share, in their order:
        the pair and wall contact lists with their histories, the stiffnesses, the damping
        and the friction law."""
        rest = self.restitution
        on, wx, facing = self._wall_args()
        return (
            self.pi,
            self.pj,
            self.p_active,
            self.p_damping,
            self.p_xi,
            self.p_sliding,
            on,
            wx,
            facing,
            self.w_active,
            self.w_damping,
            self.w_xi,
            self.w_sliding,
            self.k_n,
            self.k_t,
            self.k_n,
            self.k_t,
            self.law.tangential_damping,
            rest.e0,
            rest.e_min,
            rest.v_star,
            self.zeta_table,
            self.e_low,
            self.e_high,
            self.law.friction_static,
            self.law.friction_dynamic,
        )

    def _forces(self, state: State, h: float) -> None:
        ks.contact_forces(
            state.R,
            state.V,
            state.radius,
            state.mass,
            *self._contact_args(),
            h,
            self.Fc,
            np.zeros(0, np.int64),
            np.zeros((3, 0)),
            self.stats,
        )

    # ------------------------------------------------------------------ the interface
    def resolve(self, state: State, A: np.ndarray, dt: float, t: float, phi: float) -> ContactImpulses:
        """No impulses: the contacts act as forces inside the sub-steps."""
        out = ContactImpulses.none(state.count)
        out.count = int(np.count_nonzero(self.p_active)) + int(np.count_nonzero(self.w_active))
        return out

    def commit(self, impulses: ContactImpulses) -> None:
        pass

    def substep_for(self, state: State, dt: float) -> tuple[int, float]:
        """(count, length) of the sub-steps of an outer step dt: at most dt_c each, and no
        particle moving more than 2.5 % of the neighbour skin in one."""
        v_max = float(np.sqrt((state.V**2).sum(axis=0)).max()) if state.count else 0.0
        h = self.substep
        if v_max > 0.0:
            h = min(h, 0.025 * self.skin / v_max)
        n = max(1, math.ceil(dt / h - 1e-9))
        return n, dt / n

    def advance(self, state: State, R: np.ndarray, V: np.ndarray, dt: float) -> float:
        """Advance R, V (3, N), in place, through the sub-steps of an outer step dt; returns
        the work (J) of the contact forces that their springs did not store: minus what the
        dashpots and friction dissipated."""
        t0 = time.perf_counter()
        stored_before = self.stored_energy(state)
        n, h = self.substep_for(state, dt)
        ex, ey, ez = self.E
        bx, by, bz = self.B
        electric_on = any(self.E)
        rotate = any(self.B)
        work_before = self.stats[0]
        V_half = np.empty_like(V)
        R_old = np.empty_like(R)
        F_old = np.empty_like(V)
        V_pred = np.empty_like(V)
        done = 0
        while done < n:
            # room for every contact of the list to begin in one sub-step
            start_i = np.zeros(state.count + 2 * self.pi.size + 2, np.int64)
            start_J = np.zeros((3, start_i.size))
            step = kss.substeps(
                n - done,
                h,
                R,
                V,
                state.radius,
                state.mass,
                state.inv_mass,
                state.charge,
                ex,
                ey,
                ez,
                self.x_from,
                electric_on,
                bx,
                by,
                bz,
                rotate,
                *self._contact_args(),
                self.R_build,
                0.45 * self.skin,
                self.Fc,
                self.stats,
                V_half,
                R_old,
                F_old,
                V_pred,
                start_i,
                start_J,
            )
            done += step
            if done < n:
                self.solve_seconds += time.perf_counter() - t0
                moved = dataclasses.replace(state, R=R, V=V)
                self.rebuild(moved)
                t0 = time.perf_counter()
        self.substeps_done += n
        moved = dataclasses.replace(state, R=R, V=V)
        work = float(self.stats[0] - work_before) + self.stored_energy(moved) - stored_before
        self.solve_seconds += time.perf_counter() - t0
        return work

    def stored_energy(self, state: State) -> float:
        on, wx, facing = self._wall_args()
        return float(
            ks.contact_energy(
                state.R,
                state.radius,
                self.pi,
                self.pj,
                self.p_active,
                self.p_xi,
                on,
                wx,
                facing,
                self.w_active,
                self.w_xi,
                self.k_n,
                self.k_t,
                self.k_n,
                self.k_t,
            )
        )

    def overlaps(self, state: State) -> tuple[float, float, int]:
        if not self.pairs_on or state.count < 2:
            return 0.0, 0.0, 0
        zeros = np.zeros_like(state.V)
        capacity = max(64, 16 * state.count)
        while True:
            out_i = np.zeros(capacity, np.int64)
            out_j = np.zeros(capacity, np.int64)
            found = kd.find_pair_candidates(
                state.R,
                zeros,
                zeros,
                state.radius,
                0.0,
                0.0,
                2.0 * float(state.radius.max()) * 1.01,
                out_i,
                out_j,
            )
            if found <= capacity:
                break
            capacity = 2 * found
        largest, mean, count = kd.overlap_stats(out_i[:found], out_j[:found], state.R, state.radius)
        return float(largest), float(mean), int(count)

    def describe(self) -> dict:
        """What the run reports about its contact model (docs/model.md §10)."""
        a = self.law
        rest = self.restitution
        zeta_min = laws.damping_ratio(rest.e_min if not rest.constant else rest.e0)
        return {
            "model": "soft",
            "stiffness_n_per_m": self.k_n,
            "tangential_stiffness_n_per_m": self.k_t,
            "approach_speed_m_per_s": self.v_ref,
            "max_overlap_target_radii": a.max_overlap if a.stiffness <= 0.0 else None,
            "contact_time_s": self.contact_time,
            "contact_time_damped_s": laws.contact_time(self.k_n, 0.5 * float(self._m_ref()), zeta_min),
            "substep_s": self.substep,
            "substeps": self.substeps_done,
            "neighbour_rebuilds": self.rebuilds,
            "neighbour_skin_radii": a.neighbour_skin,
            "run_max_pair_overlap": float(self.stats[1]),
            "run_max_wall_penetration": float(self.stats[2]),
        }

    def _m_ref(self) -> float:
        p = self.scene.particles
        a = min(p.radii) if p.radii else p.radius
        return p.density * 4.0 / 3.0 * math.pi * a**3
