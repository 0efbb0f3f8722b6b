"""The paper's impulse rule taken literally [docs/model.md §3], kept for comparison.

Geometric detection (touching and approaching), one pass from the start state, the
impulse P = mu_red ((1 + e) c + A delta_t) with delta_t = gamma dt, and the stick test
against mu_s in every step (``kernels.impulses.paper_impulses``). The whole impulse is
handed to the integrator as J_imp. It fails the checks of docs/model.md §3 (resting loads,
stacks, stick decided every step): the verification report shows where.
"""

from __future__ import annotations

import time

import numpy as np

from ..kernels import impulses as ki
from ..scene import Scene
from ..state import State
from .base import ContactImpulses
from .detection import CandidateFinder, geometry


class PaperImpulses:
    """The paper's rule (``contact.rule = "paper"``): no memory between steps."""

    def __init__(self, scene: Scene, state: State):
        assert scene.contact is not None
        self.scene = scene
        self.law = scene.contact
        self.restitution = scene.contact.restitution_law
        self.finder = CandidateFinder(
            scene.contact.particles, scene.wall if scene.wall is not None and scene.contact.wall else None
        )
        self.solve_seconds = 0.0

    @property
    def detect_seconds(self) -> float:
        return self.finder.seconds

    def commit(self, impulses: ContactImpulses) -> None:
        pass

    def reset(self, state: State) -> None:
        pass

    def overlaps(self, state: State) -> tuple[float, float, int]:
        return self.finder.overlaps(state)

    def describe(self) -> dict:
        """What the run reports about its contact model."""
        return {"model": "impulse", "rule": "paper", "gamma": self.law.gamma}

    def resolve(self, state: State, A: np.ndarray, dt: float, t: float, phi: float) -> ContactImpulses:
        n = state.count
        ci, cj = self.finder.candidates(state, state.V, A, dt, self.law.skin)
        t0 = time.perf_counter()
        out = ContactImpulses(J_imp=np.zeros((3, n)), J_load=np.zeros((3, n)), count=ci.size, ci=ci, cj=cj)
        if ci.size:
            law, rest = self.law, self.restitution
            nrm, gap, closing, push, mu_red = geometry(state, A, ci, cj, self.scene.wall)
            ki.paper_impulses(
                ci,
                cj,
                nrm,
                gap,
                closing,
                push,
                mu_red,
                state.R,
                state.V,
                A,
                state.inv_mass,
                law.gamma * dt,
                rest.e0,
                rest.e_min,
                rest.v_star,
                law.friction_static,
                law.friction_dynamic,
                out.J_imp,
            )
            out.impacts = int(np.count_nonzero((gap <= 0.0) & (closing > 0.0)))
            out.passes = 1
        self.solve_seconds += time.perf_counter() - t0
        return out
