"""Contact resolution for one step: detection, targets, sequential impulses [MODEL.md 3].

The ``split`` rule (default), from the state at the start of the step
("collide, then stream"):

1. candidates: pairs and wall contacts whose gap may close within the step,
   gap <= max(c, c + A dt, 0) dt + skin (predictive; by gap alone for resting pairs);
2. each contact's target closing speed (``kernels.contacts.contact_targets``):
   a bounce -e c for an impact, gap/dt for a pair still apart, a small separating
   bias for overlap beyond the slop;
3. the impulsive phase: sequential impulses on the start velocities until every
   contact meets its target -> v+ = v^L + J_imp/m (what streams);
4. the load phase: the same passes on v+ + dt F^L/m, warm-started from the previous
   step -> J_load, the impulse that carries the smooth push over the step; it enters
   the velocity update like a force (MODEL.md 4).

Friction is a cone |T| <= mu P per phase, with mu fixed for the step: mu_s for a
contact that stuck in the previous step, mu_d for one that was sliding (kinetic until
it stops); a new contact gets the verdict of an isolated stick test. Restitution is
frozen at the approach speed a contact had when it was first seen at a distance.
Every impulse acts equal and opposite, so particle-particle contacts conserve
momentum to round-off.

The ``paper`` rule is the paper's impulse taken literally (geometric detection, one
pass, stick test against mu_s every step), kept for comparison.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .kernels.jit import jit
from .kernels import detection as kd
from .kernels import impulses as kc
from .scene import Scene
from .state import State


@dataclass
class ContactMemory:
    """What a contact remembers from one accepted step to the next (sorted by key)."""

    keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    approach: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sliding: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    slide_start: np.ndarray = field(default_factory=lambda: np.zeros(0))
    slide_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    pn_load: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pt_load: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)))
    dt: float = 1.0


@dataclass
class ContactStep:
    """Impulses of one step attempt (3, N) and what to remember if it is accepted."""

    J_imp: np.ndarray
    J_load: np.ndarray
    count: int = 0
    impacts: int = 0
    passes: int = 0
    capped: int = 0
    memory: ContactMemory | None = None
    stops: list = field(default_factory=list)
    ci: np.ndarray | None = None
    cj: np.ndarray | None = None
    rounds: int = 0


def _pair_radius(state: State, ci: np.ndarray, cj: np.ndarray) -> np.ndarray:
    return np.where(cj >= 0, np.minimum(state.radius[ci], state.radius[np.maximum(cj, 0)]), state.radius[ci])


def _slip_vector(ci: np.ndarray, cj: np.ndarray, nrm: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Tangential relative velocity (3, M) of i against j (the wall: at rest)."""
    rel = V[:, ci] - np.where(cj >= 0, V[:, np.maximum(cj, 0)], 0.0)
    return rel - (rel * nrm).sum(axis=0) * nrm


def _slip_speed(ci, cj, nrm, V) -> np.ndarray:
    return np.sqrt((_slip_vector(ci, cj, nrm, V) ** 2).sum(axis=0))


def _lookup(sorted_keys: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(found, index) of ``keys`` in the sorted array ``sorted_keys``."""
    if sorted_keys.size == 0:
        return np.zeros(keys.size, np.bool_), np.zeros(keys.size, np.int64)
    order = np.argsort(sorted_keys, kind="stable") if np.any(np.diff(sorted_keys) < 0) else None
    base = sorted_keys if order is None else sorted_keys[order]
    pos = np.minimum(np.searchsorted(base, keys), base.size - 1)
    found = base[pos] == keys
    return found, (pos if order is None else order[pos])


@jit
def _friction_verdict(ci, cj, nrm, V, A, mu_red, target, closing, push, dt, mu_s, mu_d, out_mu, out_sliding):
    """Isolated stick test for new contacts: stick if |J_stick| <= mu_s P (estimates)."""
    for k in range(ci.size):
        i = ci[k]
        j = cj[k]
        rx = V[0, i]
        ry = V[1, i]
        rz = V[2, i]
        ax = A[0, i]
        ay = A[1, i]
        az = A[2, i]
        if j >= 0:
            rx -= V[0, j]
            ry -= V[1, j]
            rz -= V[2, j]
            ax -= A[0, j]
            ay -= A[1, j]
            az -= A[2, j]
        nx = nrm[0, k]
        ny = nrm[1, k]
        nz = nrm[2, k]
        rn = rx * nx + ry * ny + rz * nz
        an = ax * nx + ay * ny + az * nz
        sx = (rx - rn * nx) + (ax - an * nx) * dt
        sy = (ry - rn * ny) + (ay - an * ny) * dt
        sz = (rz - rn * nz) + (az - an * nz) * dt
        stick = mu_red[k] * math.sqrt(sx * sx + sy * sy + sz * sz)
        normal = mu_red[k] * (max(closing[k] - target[k], 0.0) + max(push[k] * dt, 0.0))
        if stick <= mu_s * normal:
            out_mu[k] = mu_s
            out_sliding[k] = 0
        else:
            out_mu[k] = mu_d
            out_sliding[k] = 1


class ContactSolver:
    """Resolves the contacts of a step for the split or the paper rule."""

    def __init__(self, scene: Scene, state: State):
        assert scene.contact is not None
        self.scene = scene
        self.law = scene.contact
        self.pairs_on = scene.contact.particles
        self.wall_on = scene.wall is not None and scene.contact.wall
        self.key_base = int(state.count) + 1
        self.memory = ContactMemory()
        self._pi = np.zeros(64, np.int64)
        self._pj = np.zeros(64, np.int64)
        self.detect_seconds = 0.0
        self.solve_seconds = 0.0

    # ------------------------------------------------------------------ detection
    def candidates(self, state: State, V: np.ndarray, A: np.ndarray, dt: float, skin: float | None = None
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Pairs (j >= 0) and wall contacts (j = -1) whose gap may close within dt at velocities V.

        ``skin`` (fraction of the radius, default the contact skin) is added to the reach;
        a negative value asks for pairs that would overlap by more than that.
        """
        t0 = time.perf_counter()
        law = self.law
        skin = law.skin if skin is None else skin
        parts_i, parts_j = [], []
        if self.pairs_on and state.count > 1:
            speed = float(np.sqrt((V ** 2).sum(axis=0)).max())
            accel = float(np.sqrt((A ** 2).sum(axis=0)).max())
            a_max = float(state.radius.max())
            cell = 2.0 * a_max + 2.0 * (speed + accel * dt) * dt + max(skin, 0.0) * a_max
            if not math.isfinite(cell):
                cell = 2.0 * a_max
            while True:
                found = kd.find_pair_candidates(state.R, V, A, state.radius, dt, skin, cell,
                                                self._pi, self._pj)
                if found <= self._pi.size:
                    break
                self._pi = np.zeros(2 * found, np.int64)
                self._pj = np.zeros(2 * found, np.int64)
            parts_i.append(self._pi[:found].copy())
            parts_j.append(self._pj[:found].copy())
        if self.wall_on:
            w = self.scene.wall
            out = np.empty(state.count, np.int64)
            found = kd.find_wall_candidates(state.R, V, A, state.radius, w.x, float(w.facing),
                                            dt, skin, out)
            parts_i.append(out[:found])
            parts_j.append(np.full(found, -1, np.int64))
        self.detect_seconds += time.perf_counter() - t0
        if not parts_i:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate(parts_i), np.concatenate(parts_j)

    def _keys(self, state: State, ci: np.ndarray, cj: np.ndarray) -> np.ndarray:
        partner = np.where(cj >= 0, state.ids[np.maximum(cj, 0)], self.key_base - 1)
        return state.ids[ci] * self.key_base + partner

    # ------------------------------------------------------------------ solve
    def solve(self, state: State, A: np.ndarray, dt: float, t: float, phi: float = 0.5) -> ContactStep:
        """Impulses for a step of length dt from ``state`` with smooth accelerations A = F/m.

        Candidates are found from the start velocities; after a solve, the pairs that the
        solved motion (phi v_end + (1 - phi) v+, what moves the positions) would bring
        into contact are added and the set is solved again, warm-started, until no pair
        is added (at most ``MAX_ROUNDS``): a particle slowed by the wall must stop the one
        behind it in the same step.
        """
        n = state.count
        ci, cj = self.candidates(state, state.V, A, dt)
        t0 = time.perf_counter()
        step = ContactStep(J_imp=np.zeros((3, n)), J_load=np.zeros((3, n)), count=ci.size, ci=ci, cj=cj)
        if ci.size == 0:
            step.memory = ContactMemory(dt=dt)
            self.solve_seconds += time.perf_counter() - t0
            return step
        if self.law.rule == "paper":
            self._solve_paper(state, A, dt, ci, cj, step)
            self.solve_seconds += time.perf_counter() - t0
            return step
        ci, cj = self._order(state, ci, cj)
        warm = None
        for _ in range(self.MAX_ROUNDS):
            sol = self._solve_set(state, A, dt, t, ci, cj, warm)
            V_eff = phi * sol["U_end"] + (1.0 - phi) * sol["U"]
            self.solve_seconds += time.perf_counter() - t0
            # only pairs the solved motion would push deeper than the slop: shallower ones
            # are caught by the next step's detection and bias
            ni, nj = self.candidates(state, V_eff, np.zeros_like(A), dt, skin=-self.law.slop)
            t0 = time.perf_counter()
            new_keys = self._keys(state, ni, nj)
            fresh = ~np.isin(new_keys, sol["keys"])
            if not fresh.any():
                break
            ci, cj = self._order(state, np.concatenate([ci, ni[fresh]]), np.concatenate([cj, nj[fresh]]))
            warm = sol
            step.rounds += 1
        self._finish(state, dt, t, sol, step)
        self.solve_seconds += time.perf_counter() - t0
        return step

    MAX_ROUNDS = 8

    def _order(self, state, ci, cj):
        """Contacts sorted from the wall outwards (wall contacts first, then pairs by the
        distance of their midpoint from the wall), so a pass carries support up a pile."""
        x = state.R[0]
        mid = np.where(cj >= 0, 0.5 * (x[ci] + x[np.maximum(cj, 0)]), x[ci])
        if self.scene.wall is not None:
            dist = np.abs(self.scene.wall.x - mid) + np.where(cj >= 0, 0.0, -1e300)
        else:
            dist = mid
        order = np.argsort(dist, kind="stable")
        return ci[order], cj[order]

    def _solve_paper(self, state, A, dt, ci, cj, step) -> None:
        law = self.law
        g = self._geometry(state, A, ci, cj)
        v_star = law.v_star if law.law == "velocity" else math.inf
        e_min = law.restitution_min if law.law == "velocity" else law.restitution
        kc.paper_impulses(ci, cj, g["nrm"], g["gap"], g["closing"], g["push"], g["mu_red"], state.R,
                          state.V, A, state.inv_mass, law.gamma * dt, law.restitution, e_min, v_star,
                          law.friction_static, law.friction_dynamic, step.J_imp)
        step.impacts = int(np.count_nonzero((g["gap"] <= 0.0) & (g["closing"] > 0.0)))
        step.passes = 1
        step.memory = ContactMemory(dt=dt)

    def _geometry(self, state, A, ci, cj) -> dict:
        m = ci.size
        w = self.scene.wall
        g = {"nrm": np.empty((3, m)), "gap": np.empty(m), "closing": np.empty(m), "push": np.empty(m),
             "mu_red": np.empty(m)}
        kd.contact_geometry(ci, cj, state.R, state.V, A, state.radius, state.inv_mass,
                            w.x if w is not None else 0.0, float(w.facing) if w is not None else -1.0,
                            g["nrm"], g["gap"], g["closing"], g["push"], g["mu_red"])
        return g

    def _solve_set(self, state, A, dt, t, ci, cj, warm) -> dict:
        """Targets, friction coefficients and both phases for one candidate set."""
        law = self.law
        m = ci.size
        g = self._geometry(state, A, ci, cj)
        nrm, gap, closing, push, mu_red = g["nrm"], g["gap"], g["closing"], g["push"], g["mu_red"]
        dt_collision = law.gamma * dt
        v_star = law.v_star if law.law == "velocity" else math.inf
        e_min = law.restitution_min if law.law == "velocity" else law.restitution
        keys = self._keys(state, ci, cj)
        mem = self.memory
        known, pos = _lookup(mem.keys, keys)

        def recall(values: np.ndarray, default):
            return np.where(known, values[pos], default) if mem.keys.size else np.full(m, default)

        approach = recall(mem.approach, 0.0)
        target = np.empty(m)
        impact = np.empty(m, np.bool_)
        e_used = np.empty(m)
        kc.contact_targets(ci, cj, state.radius, gap, closing, push, approach, dt, dt_collision,
                           law.skin, law.slop, law.bias, law.restitution, e_min, v_star,
                           target, impact, e_used)
        mu = np.empty(m)
        sliding = np.empty(m, np.int8)
        _friction_verdict(ci, cj, nrm, state.V, A, mu_red, target, closing, push, dt,
                          law.friction_static, law.friction_dynamic, mu, sliding)
        was = recall(mem.sliding, -1)
        old = was >= 0
        # a new contact that is not an impact but already slips (faster than the slop per
        # step) slides: kinetic friction, as for a remembered sliding contact
        slip = _slip_speed(ci, cj, nrm, state.V)
        slipping = (~old) & (~impact) & (slip > law.slop * _pair_radius(state, ci, cj) / dt)
        sliding = np.where(slipping, 1, sliding).astype(np.int8)
        mu = np.where(slipping, law.friction_dynamic, mu)
        mu = np.where(old, np.where(was == 1, law.friction_dynamic, law.friction_static), mu)
        start_state = np.where(old, was, sliding)
        passes = law.max_passes if law.solver == "sequential" else 1
        v_tol = law.position_tolerance * float(state.radius.min()) / dt

        # warm starts: the previous round of this step (both phases), else the previous
        # step's load impulses scaled to this dt
        pn_imp = np.zeros(m)
        pt_imp = np.zeros((3, m))
        pn_load = np.zeros(m)
        pt_load = np.zeros((3, m))
        if warm is not None:
            here, where = _lookup(warm["keys"], keys)
            for name, arr in (("pn_imp", pn_imp), ("pn_load", pn_load)):
                arr[here] = warm[name][where[here]]
            for name, arr in (("pt_imp", pt_imp), ("pt_load", pt_load)):
                arr[:, here] = warm[name][:, where[here]]
        elif np.any(known):
            scale = dt / mem.dt
            pn_load[known] = mem.pn_load[pos[known]] * scale
            pt = mem.pt_load[:, pos[known]] * scale
            nk = nrm[:, known]
            pt -= (pt * nk).sum(axis=0) * nk
            pt_load[:, known] = pt
        U = state.V.copy()
        kc.apply_impulses(ci, cj, nrm, pn_imp, pt_imp, state.inv_mass, U)
        used1, ok1 = kc.sequential_impulses(ci, cj, nrm, target, mu, state.inv_mass, U, pn_imp, pt_imp,
                                            passes, law.pass_tolerance, law.relaxation, v_tol)
        U0 = U + dt * A
        U2 = U0.copy()
        kc.apply_impulses(ci, cj, nrm, pn_load, pt_load, state.inv_mass, U2)
        load_passes = min(passes, law.max_passes_load) if (warm is not None or np.any(known)) else passes
        used2, ok2 = kc.sequential_impulses(ci, cj, nrm, target, mu, state.inv_mass, U2, pn_load, pt_load,
                                            load_passes, law.pass_tolerance, law.relaxation, v_tol)
        return {"ci": ci, "cj": cj, "keys": keys, "known": known, "pos": pos, "gap": gap,
                "closing": closing, "approach": approach, "impact": impact, "target": target, "mu": mu,
                "was": was, "start_state": start_state, "nrm": nrm,
                "pn_imp": pn_imp, "pt_imp": pt_imp, "pn_load": pn_load,
                "pt_load": pt_load, "U": U, "U0": U0, "U_end": U2, "passes": used1 + used2,
                "capped": int(not ok1) + int(not ok2), "recall": recall}

    def _finish(self, state, dt, t, sol, step: ContactStep) -> None:
        """Impulses per particle and the memory to keep if the step is accepted."""
        law = self.law
        ci, cj, keys = sol["ci"], sol["cj"], sol["keys"]
        step.ci, step.cj, step.count = ci, cj, ci.size
        step.J_imp = (sol["U"] - state.V) * state.mass
        step.J_load = (sol["U_end"] - sol["U0"]) * state.mass
        step.passes = sol["passes"]
        step.capped = sol["capped"]
        impact = sol["impact"]
        step.impacts = int(np.count_nonzero(impact & (sol["target"] < 0.0)))  # those that rebound
        mu, recall = sol["mu"], sol["recall"]
        total_n = sol["pn_imp"] + sol["pn_load"]
        total_t = np.sqrt(((sol["pt_imp"] + sol["pt_load"]) ** 2).sum(axis=0))
        loaded = total_n > 0.0
        now_sliding = loaded & (total_t >= mu * total_n * (1.0 - 1e-6)) & (total_t > 0.0)
        # a slide whose slip reverses within the step passed through rest: it stopped, and
        # static friction decides the next step
        w0 = _slip_vector(ci, cj, sol["nrm"], state.V)
        w1 = _slip_vector(ci, cj, sol["nrm"], sol["U_end"])
        reversed_slip = (w0 * w1).sum(axis=0) < 0.0
        now_sliding &= ~reversed_slip
        new_sliding = np.where(loaded, now_sliding.astype(np.int8), np.int8(-1))
        a_pair = np.where(cj >= 0, np.minimum(state.radius[ci], state.radius[np.maximum(cj, 0)]),
                          state.radius[ci])
        gap, closing, approach = sol["gap"], sol["closing"], sol["approach"]
        apart = gap > law.skin * a_pair
        new_approach = np.where(impact, 0.0, np.where(apart & (closing > 0.0),
                                                      np.maximum(approach, closing), 0.0))
        prev_start = recall(self.memory.slide_start, t)
        prev_steps = recall(self.memory.slide_steps, 0)
        continuing = sol["start_state"] == 1
        slide_start = np.where(continuing, prev_start, t)
        slide_steps = np.where(new_sliding == 1, np.where(continuing, prev_steps + 1, 1), 0)
        stopped = continuing & (new_sliding == 0)
        step.stops = [(float(t + dt - prev_start[k]), int(prev_steps[k]) + 1) for k in np.nonzero(stopped)[0]]
        order = np.argsort(keys, kind="stable")
        step.memory = ContactMemory(
            keys=keys[order], approach=new_approach[order], sliding=new_sliding[order],
            slide_start=slide_start[order], slide_steps=slide_steps[order].astype(np.int64),
            pn_load=sol["pn_load"][order], pt_load=sol["pt_load"][:, order], dt=dt)

    def commit(self, step: ContactStep) -> None:
        """Remember the accepted step's contacts (rejected attempts leave no trace)."""
        if step.memory is not None:
            self.memory = step.memory

    def overlaps(self, state: State) -> tuple[float, float, int]:
        """Largest and mean pair overlap (fraction of radius) and the overlapping count."""
        if not self.pairs_on or state.count < 2:
            return 0.0, 0.0, 0
        zeros = np.zeros_like(state.V)
        cell = 2.0 * float(state.radius.max()) * 1.01
        while True:
            found = kd.find_pair_candidates(state.R, zeros, zeros, state.radius, 0.0, 0.0, cell,
                                            self._pi, self._pj)
            if found <= self._pi.size:
                break
            self._pi = np.zeros(2 * found, np.int64)
            self._pj = np.zeros(2 * found, np.int64)
        largest, mean, count = kd.overlap_stats(self._pi[:found], self._pj[:found], state.R, state.radius)
        return float(largest), float(mean), int(count)
