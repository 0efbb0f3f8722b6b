"""The smooth force of a scene: an explicit sum of the terms it switches on.

    F_i = F_i^nf (near field or spring) + F_i^env (q (E + v x B)) + F_i^wall-penalty

(``skip_magnetic``: leave q v x B out, for the Boris pusher, which turns v itself.)

[MODEL.md 2]. :class:`ForceModel` is built once per scene (and again when
particles are removed); it holds only the kernels of the terms that are on, so a
term that is off is never called and never branched on inside a loop. The pair
kernel is chosen by exponent: ``near_field_b12`` for the reference law
(beta1 = 1, beta2 = 2, no ``pow``), ``near_field_general`` otherwise.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .kernels import body
from .kernels import near_field as nf
from .scene import Scene
from .state import State


class ForceModel:
    """Sum of the scene's smooth force terms; evaluates F (3, N) in newtons.

    ``evaluate(R, V, mask, F)`` overwrites F with the total smooth force at positions
    R and velocities V; ``mask`` (N,) marks the particles inside the E region (see
    :meth:`field_mask`). ``kernel_seconds`` accumulates the time of the near-field
    pair kernel, ``evaluations`` counts calls.
    """

    def __init__(self, scene: Scene, state: State, skip_magnetic: bool = False):
        self.scene = scene
        self.skip_magnetic = skip_magnetic
        self.terms: list[tuple[str, Callable]] = []
        self.kernel_seconds = 0.0
        self.evaluations = 0
        self.velocity_dependent = False
        self._pair_term: Callable | None = None
        self.rebuild(state)

    # The terms capture the constant per-particle arrays of ``state``; rebuild after
    # the particle set changes (removal compacts the arrays).
    def rebuild(self, state: State) -> None:
        scene = self.scene
        terms: list[tuple[str, Callable]] = []
        self._pair_term = None
        if scene.near_field is not None:
            law = scene.near_field
            if law.beta1 == 1.0 and law.beta2 == 2.0:
                a1, a2 = law.alpha1, law.alpha2

                def pair(R, V, mask, F):
                    nf.near_field_b12(R[0], R[1], R[2], a1, a2, F[0], F[1], F[2])
            else:
                a1, b1, a2, b2 = law.alpha1, law.beta1, law.alpha2, law.beta2

                def pair(R, V, mask, F):
                    nf.near_field_general(R[0], R[1], R[2], a1, b1, a2, b2, F[0], F[1], F[2])
            self._pair_term = pair
            if law.augment_alpha != 0.0:
                radius = state.radius
                aa, ba, da = law.augment_alpha, law.augment_beta, law.augment_delta

                def augment(R, V, mask, F):
                    nf.near_field_augment(R[0], R[1], R[2], radius, aa, ba, da, F[0], F[1], F[2])
                terms.append(("near_field_augment", augment))
        if scene.spring is not None and state.spring_i.size:
            si, sj, rest, k = state.spring_i, state.spring_j, state.spring_rest, scene.spring.stiffness

            def spring(R, V, mask, F):
                body.spring_forces(si, sj, rest, k, R, F)
            terms.append(("spring", spring))
        if scene.field is not None:
            charge = state.charge
            ex, ey, ez = scene.field.E
            bx, by, bz = scene.field.B
            if any(scene.field.E):
                def electric(R, V, mask, F):
                    body.electric_force(charge, mask, ex, ey, ez, F)
                terms.append(("electric", electric))
            if any(scene.field.B) and not self.skip_magnetic:
                self.velocity_dependent = True

                def magnetic(R, V, mask, F):
                    body.magnetic_force(charge, V, bx, by, bz, F)
                terms.append(("magnetic", magnetic))
        if scene.wall is not None and scene.wall.penalty_stiffness > 0.0:
            w = scene.wall
            radius = state.radius
            wx, facing, stiff, expo = w.x, float(w.facing), w.penalty_stiffness, w.penalty_exponent

            def penalty(R, V, mask, F):
                body.wall_penalty(R, radius, wx, facing, stiff, expo, F)
            terms.append(("wall_penalty", penalty))
        self.terms = terms
        self.has_edge = (scene.field is not None and any(scene.field.E)
                         and scene.field.E_from_x is not None)
        self.x_from = -math.inf if not self.has_edge else scene.field.E_from_x

    @property
    def names(self) -> list[str]:
        return (["near_field"] if self._pair_term else []) + [name for name, _ in self.terms]

    def field_mask(self, R: np.ndarray, mask: np.ndarray) -> None:
        """Mark the particles inside the E region (all of them when there is no edge)."""
        if self.has_edge:
            body.field_mask(R, self.x_from, mask)
        else:
            mask[:] = 1.0

    def evaluate(self, R: np.ndarray, V: np.ndarray, mask: np.ndarray, F: np.ndarray) -> None:
        F[:] = 0.0
        self.evaluations += 1
        if self._pair_term is not None:
            t0 = time.perf_counter()
            self._pair_term(R, V, mask, F)
            self.kernel_seconds += time.perf_counter() - t0
        for _, term in self.terms:
            term(R, V, mask, F)

    def energies(self, state: State) -> dict[str, float]:
        """Potential energies (J) of the switched-on conservative terms [MODEL.md 9]."""
        scene = self.scene
        R = state.R
        out = {"near_field": 0.0, "spring": 0.0, "field": 0.0, "penalty": 0.0}
        if scene.near_field is not None:
            law = scene.near_field
            out["near_field"] = float(nf.near_field_energy(R[0], R[1], R[2], law.alpha1, law.beta1,
                                                           law.alpha2, law.beta2))
        if scene.spring is not None and state.spring_i.size:
            out["spring"] = float(body.spring_energy(state.spring_i, state.spring_j,
                                                     state.spring_rest, scene.spring.stiffness, R))
        if scene.field is not None and any(scene.field.E):
            ex, ey, ez = scene.field.E
            out["field"] = float(body.electric_energy(R, state.charge, ex, ey, ez, self.x_from))
        if scene.wall is not None and scene.wall.penalty_stiffness > 0.0:
            w = scene.wall
            out["penalty"] = float(body.wall_penalty_energy(R, state.radius, w.x, float(w.facing),
                                                            w.penalty_stiffness,
                                                            w.penalty_exponent)[0])
        return out
