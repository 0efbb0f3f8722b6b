"""What every integrator shares: the attempt it returns and the failure it raises."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..contacts.base import ContactImpulses


class SimulationError(RuntimeError):
    """A run that cannot go on (divergence, step collapse); the message says when and why."""


@dataclass(frozen=True)
class Attempt:
    """One step attempt of length ``dt`` from the accepted state.

    ``R``, ``V`` (3, N): the end state. ``V_jump`` (3, N): the velocity right after the
    contacts' jump, before the smooth forces act (the ledger books the kinetic change up
    to it as contact work). ``contacts``: the impulses used. ``F_end`` (3, N) or None: the
    smooth force at the end state, when the method evaluated it there with the final
    positions (kick-drift-kick methods; the step loop then reuses it). ``K``: the last
    fixed-point iteration, ``err_1``/``err``: the error measure after the first and the
    last one (docs/model.md §4), ``converged``: whether the attempt can be accepted.
    ``contact_work``: the work of contact forces that act as forces (soft contacts).
    """

    dt: float
    R: np.ndarray
    V: np.ndarray
    V_jump: np.ndarray
    contacts: ContactImpulses
    F_end: np.ndarray | None = None
    K: int = 1
    err_1: float = 0.0
    err: float = 0.0
    converged: bool = True
    #: work (J) done by contact forces inside the attempt (soft contacts, sub-stepped)
    contact_work: float = 0.0
