"""The smooth force of a scene: the explicit sum of the terms it switches on [docs/model.md §2].

    F_i = F_i^nf (near field, augmentation, spring) + q_i (E + v_i x B) + F_i^wall-penalty

:class:`ForceModel` takes its terms from ``solver.terms`` (the one registry), minus
those the integrator handles itself (Boris turns v about B: it leaves ``magnetic`` out),
and holds only the forces of the terms that are on: a term that is off is never called
and never branched on inside a loop. The same registry gives the ledger's energies.
"""

from __future__ import annotations

import time

import numpy as np

from .kernels import body
from .scene import Scene
from .state import State
from .terms import LEDGER_COLUMNS, Force, active_terms, field_region_start


class ForceModel:
    """Sum of the scene's smooth force terms; evaluates F (3, N) in newtons.

    ``evaluate(R, V, mask, F)`` overwrites F with the total smooth force at positions R
    and velocities V; ``mask`` (N,) marks the particles inside the E region
    (:meth:`field_mask`). ``kernel_seconds`` accumulates the near-field pair kernel's
    time, ``evaluations`` counts calls.
    """

    def __init__(self, scene: Scene, state: State, leave_out: tuple[str, ...] = ()):
        self.scene = scene
        self.leave_out = leave_out
        self.kernel_seconds = 0.0
        self.evaluations = 0
        self.x_from = field_region_start(scene)
        self.has_edge = bool(np.isfinite(self.x_from))
        self.rebuild(state)

    def rebuild(self, state: State) -> None:
        """Build the term forces for ``state``'s particles (again after a removal, which
        compacts the per-particle arrays the forces hold)."""
        on = [t for t in active_terms(self.scene) if t.build is not None and t.name not in self.leave_out]
        self.names = [t.name for t in on]
        self.velocity_dependent = "magnetic" in self.names
        self._pair: Force | None = None
        self._terms: list[Force] = []
        built = {}
        for term in on:
            force = built[term.name] = term.build(self.scene, state)
            if term.name == "near_field":
                self._pair = force  # timed on its own: the kernel the benchmarks quote
            else:
                self._terms.append(force)
        #: what the near-field sum ran as (method, theta, measured error; solver/near_field.py)
        self.near_field_info = dict(getattr(self._pair, "info", {})) if self._pair is not None else {}
        self._energies = []
        for t in active_terms(self.scene):
            own = getattr(built.get(t.name), "energy", None)
            if own is not None:
                self._energies.append((t.ledger, lambda scene, st, own=own: own(st)))
            elif t.energy is not None:
                self._energies.append((t.ledger, t.energy))

    def field_mask(self, R: np.ndarray, mask: np.ndarray) -> None:
        """Mark the particles inside the E region (all of them when there is no edge)."""
        if self.has_edge:
            body.field_mask(R, self.x_from, mask)
        else:
            mask[:] = 1.0

    def evaluate(self, R: np.ndarray, V: np.ndarray, mask: np.ndarray, F: np.ndarray) -> None:
        F[:] = 0.0
        self.evaluations += 1
        if self._pair is not None:
            t0 = time.perf_counter()
            self._pair(R, V, mask, F)
            self.kernel_seconds += time.perf_counter() - t0
        for force in self._terms:
            force(R, V, mask, F)

    def describe(self, state: State) -> dict:
        """The near field's record, with the tree's error measured again at ``state``
        (``final_error_median`` ...): a run reports both ends."""
        if self._pair is not None and hasattr(self._pair, "measure"):
            self._pair.measure(state.R, "final_")
            self.near_field_info = dict(self._pair.info)
        return self.near_field_info

    def energies(self, state: State) -> dict[str, float]:
        """Potential energies (J) of the switched-on terms by ledger column [docs/model.md §9]."""
        out = dict.fromkeys(LEDGER_COLUMNS, 0.0)
        for column, energy in self._energies:
            out[column] += energy(self.scene, state)
        return out
