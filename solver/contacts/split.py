"""The split contact rule [docs/model.md §3, 4]: impulsive and load-bearing impulses.

From the state at the start of the step ("collide, then stream"):

1. candidates: pairs and wall contacts whose gap may close within the step
   (``detection``; by gap alone for resting pairs);
2. each contact's target closing speed (``kernels.impulses.contact_targets``): a bounce
   -e c for an impact, gap/dt for a pair still apart, a small separating bias for
   overlap beyond the slop;
3. the impulsive phase: sequential impulses on the start velocities until every contact
   meets its target -> v+ = v^L + J_imp/m (what streams);
4. the load phase: the same passes on v+ + dt F^L/m, warm-started from the previous
   step -> J_load, the impulse that carries the smooth push over the step; it enters the
   velocity update like a force (docs/model.md §4); a kinetic slide that stops within the
   step is located there and the static test applied from the stop on;
5. re-detection: pairs that the solved motion would bring into contact are added and
   the set is solved again, warm-started, until none is added (at most ``MAX_ROUNDS``):
   a particle slowed by the wall must stop the one behind it in the same step.

Friction is a cone |T| <= mu P per phase, with mu fixed for the step
(``kernels.friction``: kinetic until it stops). Restitution is frozen at the approach
speed a contact had when first seen at a distance. Every impulse acts equal and
opposite, so particle-particle contacts conserve momentum to round-off.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..kernels import friction as kf
from ..kernels import impulses as ki
from ..scene import Scene
from ..state import State
from .base import ContactImpulses
from .detection import CandidateFinder, geometry, order_from_wall
from .memory import ContactMemory, Recall, contact_keys, lookup


@dataclass
class ContactSet:
    """One solved candidate set of a step attempt (M contacts).

    Geometry at the start of the step: ``nrm`` (3, M), ``gap``, ``closing`` (m, m/s).
    ``approach`` the remembered approach speed, ``target`` the target closing speed,
    ``impact`` which are impacts, ``mu`` the step's friction coefficient,
    ``start_state`` the friction state at the start (``kernels.friction``).
    Accumulated impulses (N s): ``pn_imp``, ``pt_imp`` (3, M) of the impulsive phase,
    ``pn_load``, ``pt_load`` of the load phase. Velocities (3, N): ``U`` after the
    impulsive phase (v+), ``U0`` = v+ + dt A, ``U_end`` after the load phase.
    """

    ci: np.ndarray
    cj: np.ndarray
    keys: np.ndarray
    recall: Recall
    nrm: np.ndarray
    gap: np.ndarray
    closing: np.ndarray
    approach: np.ndarray
    target: np.ndarray
    impact: np.ndarray
    mu: np.ndarray
    start_state: np.ndarray
    pn_imp: np.ndarray
    pt_imp: np.ndarray
    pn_load: np.ndarray
    pt_load: np.ndarray
    U: np.ndarray
    U0: np.ndarray
    U_end: np.ndarray
    passes: int
    capped: int
    mu_red: np.ndarray


class SplitImpulses:
    """The split rule (``contact.rule = "split"``, the default)."""

    MAX_ROUNDS = 8

    def __init__(self, scene: Scene, state: State):
        assert scene.contact is not None
        self.scene = scene
        self.law = scene.contact
        self.restitution = scene.contact.restitution_law
        self.finder = CandidateFinder(
            scene.contact.particles, scene.wall if scene.wall is not None and scene.contact.wall else None
        )
        self.key_base = int(state.count) + 1
        self.memory = ContactMemory()
        self.solve_seconds = 0.0
        #: the integrator's order and the steps a long friction stop needs with it (set by
        #: the step loop; the step limits and the coarse-step warning use the same rule)
        self.order = 2
        self.long_steps = scene.integrator.resolution_steps

    @property
    def detect_seconds(self) -> float:
        return self.finder.seconds

    def commit(self, impulses: ContactImpulses) -> None:
        if impulses.memory is not None:
            self.memory = impulses.memory

    def reset(self, state: State) -> None:
        self.memory = ContactMemory()

    def overlaps(self, state: State) -> tuple[float, float, int]:
        return self.finder.overlaps(state)

    def describe(self) -> dict:
        """What the run reports about its contact model."""
        c = self.law
        return {
            "model": "impulse",
            "rule": "split",
            "solver": c.solver,
            "skin_radii": c.skin,
            "slop_radii": c.slop,
            "bias": c.bias,
        }

    def resolve(self, state: State, A: np.ndarray, dt: float, t: float, phi: float) -> ContactImpulses:
        n = state.count
        ci, cj = self.finder.candidates(state, state.V, A, dt, self.law.skin)
        t0 = time.perf_counter()
        out = ContactImpulses(J_imp=np.zeros((3, n)), J_load=np.zeros((3, n)), count=ci.size, ci=ci, cj=cj)
        if ci.size == 0:
            out.memory = ContactMemory(dt=dt)
            self.solve_seconds += time.perf_counter() - t0
            return out
        ci, cj = order_from_wall(state, self.scene.wall, ci, cj)
        warm = None
        for _ in range(self.MAX_ROUNDS):
            solved = self._solve_set(state, A, dt, ci, cj, warm)
            V_moving = phi * solved.U_end + (1.0 - phi) * solved.U
            self.solve_seconds += time.perf_counter() - t0
            # only pairs the solved motion would push deeper than the slop: shallower ones
            # are caught by the next step's detection and bias
            ni, nj = self.finder.candidates(state, V_moving, np.zeros_like(A), dt, -self.law.slop)
            t0 = time.perf_counter()
            fresh = ~np.isin(contact_keys(state, ni, nj, self.key_base), solved.keys)
            if not fresh.any():
                break
            ci, cj = order_from_wall(
                state, self.scene.wall, np.concatenate([ci, ni[fresh]]), np.concatenate([cj, nj[fresh]])
            )
            warm = solved
            out.rounds += 1
        located = self._locate_stops(state, dt, solved)
        self._finish(state, dt, t, solved, located, out)
        self.solve_seconds += time.perf_counter() - t0
        return out

    def _locate_stops(self, state: State, dt: float, solved: ContactSet) -> np.ndarray:
        """Stops within the step (docs/model.md §3 failure 3): a kinetic slide whose slip reverses
        within the step stopped at a fraction s of it (``kernels.friction.stop_fractions``);
        from there static friction holds if the tangential push is below mu_s P. For
        constant forces over the step that is the cone |T| <= (s mu_d + (1 - s) mu_s) P on
        the step's impulse (kinetic until s, static after): the load phase is solved
        again with that cone, warm-started. Returns which contacts were located."""
        law = self.law
        m = solved.ci.size
        fraction = np.empty(m)
        found = kf.stop_fractions(
            solved.ci,
            solved.cj,
            solved.nrm,
            state.V,
            solved.U_end,
            solved.pn_imp + solved.pn_load,
            solved.mu,
            solved.start_state,
            law.friction_static,
            fraction,
        )
        located = fraction >= 0.0
        if found == 0:
            return located
        s = fraction[located]
        solved.mu[located] = s * law.friction_dynamic + (1.0 - s) * law.friction_static
        # warm-started from the solved load phase: at most the load phase's warm budget
        passes = min(law.max_passes, law.max_passes_load) if law.solver == "sequential" else 1
        v_tol = law.position_tolerance * float(state.radius.min()) / dt
        used, ok = ki.sequential_impulses(
            solved.ci,
            solved.cj,
            solved.nrm,
            solved.target,
            solved.mu,
            state.inv_mass,
            solved.U_end,
            solved.pn_load,
            solved.pt_load,
            passes,
            law.pass_tolerance,
            law.relaxation,
            v_tol,
        )
        solved.passes += used
        solved.capped += int(not ok)
        return located

    def _solve_set(
        self, state: State, A: np.ndarray, dt: float, ci: np.ndarray, cj: np.ndarray, warm: ContactSet | None
    ) -> ContactSet:
        """Targets, friction coefficients and both phases for one candidate set."""
        law = self.law
        rest = self.restitution
        m = ci.size
        nrm, gap, closing, push, mu_red = geometry(state, A, ci, cj, self.scene.wall)
        keys = contact_keys(state, ci, cj, self.key_base)
        mem = self.memory
        recall = Recall.of(mem, keys)
        approach = recall.get(mem.approach, 0.0)
        target = np.empty(m)
        impact = np.empty(m, np.bool_)
        e_used = np.empty(m)
        ki.contact_targets(
            ci,
            cj,
            state.radius,
            gap,
            closing,
            push,
            approach,
            dt,
            law.gamma * dt,
            law.skin,
            law.slop,
            law.bias,
            rest.e0,
            rest.e_min,
            rest.v_star,
            target,
            impact,
            e_used,
        )
        mu = np.empty(m)
        start_state = np.empty(m, np.int8)
        kf.friction_coefficients(
            ci,
            cj,
            nrm,
            state.V,
            A,
            mu_red,
            target,
            closing,
            push,
            impact,
            recall.get(mem.sliding, -1).astype(np.int8),
            state.radius,
            dt,
            law.slop,
            law.friction_static,
            law.friction_dynamic,
            mu,
            start_state,
        )
        passes = law.max_passes if law.solver == "sequential" else 1
        v_tol = law.position_tolerance * float(state.radius.min()) / dt

        # warm starts: the previous round of this step (both phases), else the previous
        # step's load impulses scaled to this dt
        pn_imp = np.zeros(m)
        pt_imp = np.zeros((3, m))
        pn_load = np.zeros(m)
        pt_load = np.zeros((3, m))
        known = recall.found
        if warm is not None:
            here, where = lookup(warm.keys, keys)
            pn_imp[here] = warm.pn_imp[where[here]]
            pn_load[here] = warm.pn_load[where[here]]
            pt_imp[:, here] = warm.pt_imp[:, where[here]]
            pt_load[:, here] = warm.pt_load[:, where[here]]
        elif np.any(known):
            scale = dt / mem.dt
            pos = recall.index
            pn_load[known] = mem.pn_load[pos[known]] * scale
            pt = mem.pt_load[:, pos[known]] * scale
            nk = nrm[:, known]
            pt -= (pt * nk).sum(axis=0) * nk
            pt_load[:, known] = pt
        U = state.V.copy()
        ki.apply_impulses(ci, cj, nrm, pn_imp, pt_imp, state.inv_mass, U)
        used1, ok1 = ki.sequential_impulses(
            ci,
            cj,
            nrm,
            target,
            mu,
            state.inv_mass,
            U,
            pn_imp,
            pt_imp,
            passes,
            law.pass_tolerance,
            law.relaxation,
            v_tol,
        )
        U0 = U + dt * A
        U_end = U0.copy()
        ki.apply_impulses(ci, cj, nrm, pn_load, pt_load, state.inv_mass, U_end)
        load_passes = min(passes, law.max_passes_load) if (warm is not None or np.any(known)) else passes
        used2, ok2 = ki.sequential_impulses(
            ci,
            cj,
            nrm,
            target,
            mu,
            state.inv_mass,
            U_end,
            pn_load,
            pt_load,
            load_passes,
            law.pass_tolerance,
            law.relaxation,
            v_tol,
        )
        return ContactSet(
            ci=ci,
            cj=cj,
            keys=keys,
            recall=recall,
            nrm=nrm,
            gap=gap,
            closing=closing,
            approach=approach,
            target=target,
            impact=impact,
            mu=mu,
            start_state=start_state,
            pn_imp=pn_imp,
            pt_imp=pt_imp,
            pn_load=pn_load,
            pt_load=pt_load,
            U=U,
            U0=U0,
            U_end=U_end,
            passes=used1 + used2,
            capped=int(not ok1) + int(not ok2),
            mu_red=mu_red,
        )

    def _finish(
        self, state: State, dt: float, t: float, solved: ContactSet, located: np.ndarray, out: ContactImpulses
    ) -> None:
        """Impulses per particle and the memory to keep if the step is accepted."""
        ci, cj, keys = solved.ci, solved.cj, solved.keys
        m = ci.size
        out.ci, out.cj, out.count = ci, cj, m
        out.J_imp = (solved.U - state.V) * state.mass
        out.J_load = (solved.U_end - solved.U0) * state.mass
        out.passes = solved.passes
        out.capped = solved.capped
        out.impacts = int(np.count_nonzero(solved.impact & (solved.target < 0.0)))  # those that rebound
        prev_start = solved.recall.get(self.memory.slide_start, t)
        prev_steps = solved.recall.get(self.memory.slide_steps, 0).astype(np.int64)
        prev_distance = solved.recall.get(self.memory.slide_distance, 0.0)
        new_state = np.empty(m, np.int8)
        approach = np.empty(m)
        slide_start = np.empty(m)
        slide_steps = np.empty(m, np.int64)
        slide_distance = np.empty(m)
        stopped = np.empty(m, np.bool_)
        kf.friction_update(
            ci,
            cj,
            solved.nrm,
            state.V,
            solved.U,
            solved.U_end,
            solved.pn_imp + solved.pn_load,
            solved.pt_imp + solved.pt_load,
            solved.mu,
            solved.start_state,
            located,
            solved.gap,
            solved.closing,
            solved.approach,
            solved.impact,
            state.radius,
            self.law.skin,
            t,
            dt,
            prev_start,
            prev_steps,
            prev_distance,
            new_state,
            approach,
            slide_start,
            slide_steps,
            slide_distance,
            stopped,
        )
        a = np.where(cj >= 0, np.minimum(state.radius[ci], state.radius[np.maximum(cj, 0)]), state.radius[ci])
        out.stops = [
            (float(t + dt - prev_start[k]), int(prev_steps[k]) + 1, float(slide_distance[k] / a[k]))
            for k in np.nonzero(stopped)[0]
        ]
        g = self.scene.integrator
        out.closing_rate, out.slide_dt = kf.step_limit_measures(
            ci,
            cj,
            solved.nrm,
            state.V,
            solved.closing,
            solved.pn_load,
            solved.mu,
            solved.start_state,
            solved.mu_red,
            state.radius,
            dt,
            prev_distance,
            t - prev_start,
            self.long_steps,
            self.order,
            g.slide_tolerance,
        )
        order = np.argsort(keys, kind="stable")
        out.memory = ContactMemory(
            keys=keys[order],
            approach=approach[order],
            sliding=new_state[order],
            slide_start=slide_start[order],
            slide_steps=slide_steps[order],
            slide_distance=slide_distance[order],
            pn_load=solved.pn_load[order],
            pt_load=solved.pt_load[:, order],
            dt=dt,
        )
