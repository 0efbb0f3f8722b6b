"""The registry of physics terms [docs/model.md §2, 3, 9]: one list drives the scene's term
names, the smooth force sum and the energy ledger.

Each :class:`Term` says when a scene switches it on (``enabled``), how to build its
force for a particle set (``build``: a function ``force(R, V, mask, F)`` that ADDS the
term's force (3, N) in N into F), its stored energy (``energy``, J; or, as the near
field does, a built force with an ``energy(state)`` method of its own, computed by the
same method as its force) and the ledger column that energy is booked under. Contact
terms carry no smooth force (the contact model handles them); the magnetic term stores
no energy (it does no work).

The order of :data:`TERMS` is the order of the force sum
F = F^nf (+ augmentation) + F^spring + q E + q v x B + F^penalty, and it is part of the
arithmetic: changing it changes results in the last bits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .kernels import body
from .kernels import near_field as nf
from .near_field import near_field_force
from .scene import Scene
from .state import State

Force = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


@dataclass(frozen=True)
class Term:
    name: str
    enabled: Callable[[Scene], bool]
    build: Callable[[Scene, State], Force] | None = None
    energy: Callable[[Scene, State], float] | None = None
    ledger: str | None = None


# ------------------------------------------------------------------------ near field


def _pair_force(scene: Scene, state: State) -> Force:
    # direct or tree, resolved once per particle set (solver/near_field.py); the returned
    # force carries its own energy (the same method), which the ledger uses
    return near_field_force(scene, state)


def _augment_force(scene: Scene, state: State) -> Force:
    law = scene.near_field
    radius = state.radius
    aa, ba, da = law.augment_alpha, law.augment_beta, law.augment_delta

    def augment(R, V, mask, F):
        nf.near_field_augment(R[0], R[1], R[2], radius, aa, ba, da, F[0], F[1], F[2])

    return augment


def _augment_energy(scene: Scene, state: State) -> float:
    law = scene.near_field
    R = state.R
    return float(
        nf.near_field_augment_energy(
            R[0], R[1], R[2], state.radius, law.augment_alpha, law.augment_beta, law.augment_delta
        )
    )


# ------------------------------------------------------------------------ springs


def _spring_force(scene: Scene, state: State) -> Force:
    si, sj, rest, k = state.spring_i, state.spring_j, state.spring_rest, scene.spring.stiffness

    def spring(R, V, mask, F):
        body.spring_forces(si, sj, rest, k, R, F)

    return spring


def _spring_energy(scene: Scene, state: State) -> float:
    return float(
        body.spring_energy(state.spring_i, state.spring_j, state.spring_rest, scene.spring.stiffness, state.R)
    )


# ------------------------------------------------------------------------ fields


def field_region_start(scene: Scene) -> float:
    """x where the E region begins (m; -inf: E everywhere) [docs/model.md §7]."""
    f = scene.field
    if f is None or not any(f.E) or f.E_from_x is None:
        return -np.inf
    return f.E_from_x


def _electric_force(scene: Scene, state: State) -> Force:
    charge = state.charge
    ex, ey, ez = scene.field.E

    def electric(R, V, mask, F):
        body.electric_force(charge, mask, ex, ey, ez, F)

    return electric


def _electric_energy(scene: Scene, state: State) -> float:
    ex, ey, ez = scene.field.E
    return float(body.electric_energy(state.R, state.charge, ex, ey, ez, field_region_start(scene)))


def _magnetic_force(scene: Scene, state: State) -> Force:
    charge = state.charge
    bx, by, bz = scene.field.B

    def magnetic(R, V, mask, F):
        body.magnetic_force(charge, V, bx, by, bz, F)

    return magnetic


# ------------------------------------------------------------------------ wall


def _penalty_force(scene: Scene, state: State) -> Force:
    w = scene.wall
    radius = state.radius
    wx, facing, stiff, expo = w.x, float(w.facing), w.penalty_stiffness, w.penalty_exponent

    def penalty(R, V, mask, F):
        body.wall_penalty(R, radius, wx, facing, stiff, expo, F)

    return penalty


def _penalty_energy(scene: Scene, state: State) -> float:
    w = scene.wall
    return float(
        body.wall_penalty_energy(
            state.R, state.radius, w.x, float(w.facing), w.penalty_stiffness, w.penalty_exponent
        )[0]
    )


def _soft(scene: Scene) -> bool:
    return scene.contact is not None and scene.contact.model == "soft"


TERMS: tuple[Term, ...] = (
    # its energy is the built force's own (solver/near_field.py: by the same method)
    Term("near_field", lambda s: s.near_field is not None, _pair_force, None, "near_field"),
    Term(
        "near_field_augment",
        lambda s: s.near_field is not None and s.near_field.augment_alpha != 0.0,
        _augment_force,
        _augment_energy,
        "near_field",
    ),
    Term(
        "spring",
        lambda s: s.spring is not None and bool(s.spring.pairs),
        _spring_force,
        _spring_energy,
        "spring",
    ),
    Term(
        "electric",
        lambda s: s.field is not None and any(s.field.E),
        _electric_force,
        _electric_energy,
        "field",
    ),
    Term("magnetic", lambda s: s.field is not None and any(s.field.B), _magnetic_force),
    # the penalty is the impulse model's backstop; a soft wall contact needs none
    Term(
        "wall_penalty",
        lambda s: s.wall is not None and s.wall.penalty_stiffness > 0.0 and not _soft(s),
        _penalty_force,
        _penalty_energy,
        "contact",
    ),
    Term("wall_contact", lambda s: s.wall is not None and s.contact is not None and s.contact.wall),
    Term("particle_contact", lambda s: s.contact is not None and s.contact.particles),
)

#: the ledger's potential-energy columns, in the order of its rows; "contact" is the energy
#: stored in contact springs: the wall penalty's (impulse model) or the soft contacts'
LEDGER_COLUMNS = ("near_field", "spring", "field", "contact")


def active_terms(scene: Scene) -> list[Term]:
    """The terms the scene switches on, in the order of the force sum."""
    return [term for term in TERMS if term.enabled(scene)]


def term_names() -> tuple[str, ...]:
    return tuple(term.name for term in TERMS)
