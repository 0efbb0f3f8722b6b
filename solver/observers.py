"""What a run records, one observer each [docs/model.md §3, 4, 6, 9].

The step loop calls them in a fixed order after every accepted step (``solver/run.py``):

* :class:`StepStatistics`: step sizes, contacts, solver passes, overlaps, penetration;
* :class:`EnergyLedger`: kinetic and potential energies every ``ledger_every`` steps,
  the work of the contacts and the energy of removed particles (docs/model.md §9);
* :class:`Recorder`: snapshots every ``snapshot_every`` steps and the traces of the
  particles named in ``output.trace``;
* :class:`FrictionStops`: the friction stops (duration, steps) the coarse-step
  warning is judged on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .contacts.base import ContactImpulses
from .forces import ForceModel
from .kernels import body
from .kernels import integrate as ki
from .kernels.detection import overlap_stats
from .scene import Scene
from .state import State
from .terms import LEDGER_COLUMNS


@dataclass
class StepStatistics:
    """Counts of the accepted steps; attempts, iterations and evaluations come from the
    integrator, the step control and the force model when the summary is made."""

    accepted: int = 0
    attempts: int = 0
    dt_history: list = field(default_factory=list)
    contacts_total: int = 0
    contacts_max: int = 0
    impacts: int = 0
    passes_total: int = 0
    passes_max: int = 0
    solves: int = 0
    capped_solves: int = 0
    max_overlap: float = 0.0
    max_penetration: float = 0.0

    def contacts(self, impulses: ContactImpulses) -> None:
        """Book the contacts of an accepted step (before the state moves on)."""
        if impulses.count:
            self.contacts_total += impulses.count
            self.contacts_max = max(self.contacts_max, impulses.count)
            self.impacts += impulses.impacts
            self.passes_total += impulses.passes
            self.passes_max = max(self.passes_max, impulses.passes)
            self.capped_solves += impulses.capped
        self.solves += 1

    def step(self, dt: float, state: State, impulses: ContactImpulses, wall) -> None:
        """Book an accepted step at the new state: its size, overlaps and penetration."""
        self.accepted += 1
        self.dt_history.append(dt)
        if impulses.ci is not None and impulses.ci.size:
            largest, _, _ = overlap_stats(impulses.ci, impulses.cj, state.R, state.radius)
            self.max_overlap = max(self.max_overlap, largest)
        if wall is not None:
            _, deepest, _ = body.wall_penalty_energy(
                state.R, state.radius, wall.x, float(wall.facing), 1.0, 1.0
            )
            self.max_penetration = max(
                self.max_penetration, deepest / float(state.radius.min()) if state.count else 0.0
            )

    def summary(self, iterations: int, force_evaluations: int, rejected: int) -> dict[str, Any]:
        dts = np.asarray(self.dt_history) if self.dt_history else np.zeros(1)
        logs = np.log10(dts[dts > 0]) if np.any(dts > 0) else np.zeros(1)
        hist, edges = np.histogram(logs, bins=12, range=(float(logs.min()) - 0.01, float(logs.max()) + 0.01))
        return {
            "accepted": self.accepted,
            "rejected": rejected,
            "attempts": self.attempts,
            "iterations": iterations,
            "iterations_mean": iterations / max(self.attempts, 1),
            "iterations_per_step": iterations / max(self.accepted, 1),
            "force_evaluations": force_evaluations,
            "dt_min": float(dts.min()),
            "dt_max": float(dts.max()),
            "dt_median": float(np.median(dts)),
            "dt_histogram_log10_edges": [float(e) for e in edges],
            "dt_histogram_counts": [int(c) for c in hist],
            "contacts_mean": self.contacts_total / max(self.solves, 1),
            "contacts_max": self.contacts_max,
            "impacts": self.impacts,
            "contact_passes_mean": self.passes_total / max(self.solves, 1),
            "contact_passes_max": self.passes_max,
            "contact_solves_capped": self.capped_solves,
            "max_overlap": self.max_overlap,
            "max_penetration": self.max_penetration,
        }


class EnergyLedger:
    """Rows (t, kinetic, near_field, spring, field, contact, total, work_contact,
    energy_removed) in J; total + dissipated work is constant up to the time
    discretisation error (docs/model.md §9). ``contact``: the energy stored in contact springs
    (the wall penalty; with soft contacts their normal and tangential springs, from
    ``stored``); ``work_contact``: the work of the contacts that is not stored, i.e. minus
    what restitution, friction and dashpots dissipated."""

    COLUMNS = ("t", "kinetic", *LEDGER_COLUMNS, "total", "work_contact", "energy_removed")

    def __init__(self, forces: ForceModel, every: int, stored=None):
        self.forces = forces
        self.every = every
        #: energy (J) stored in the contacts' own springs (soft contacts), or None
        self.stored = stored
        self.rows: list[tuple] = []
        self.work_contact = 0.0
        self.energy_removed = 0.0

    def energies(self, state: State) -> dict[str, float]:
        parts = self.forces.energies(state)
        if self.stored is not None:
            parts["contact"] += float(self.stored(state))
        return parts

    def energy(self, state: State) -> float:
        return float(body.kinetic_energy(state.V, state.mass)) + sum(self.energies(state).values())

    def book_contacts(
        self,
        state: State,
        R_end: np.ndarray,
        V_jump: np.ndarray,
        impulses: ContactImpulses,
        dt: float,
        force_work: float = 0.0,
    ) -> None:
        """The contacts' work in an accepted step: the kinetic change of the jump, the
        load impulse spread over the step's displacement, and the work of contact forces
        (soft contacts: what their forces did less what their springs stored, summed over
        the sub-steps by the integrator)."""
        self.work_contact += ki.kinetic_change(state.V, V_jump, state.mass)
        if impulses.count and impulses.ci is not None:
            self.work_contact += ki.impulse_work(impulses.J_load, state.R, R_end, dt)
        if force_work:
            self.work_contact += force_work

    def book_removal(self, before: float, after: float) -> None:
        self.energy_removed += before - after

    def record(self, state: State) -> None:
        parts = self.energies(state)
        kinetic = float(body.kinetic_energy(state.V, state.mass))
        total = kinetic + sum(parts.values())
        self.rows.append(
            (
                state.t,
                kinetic,
                *(parts[c] for c in LEDGER_COLUMNS),
                total,
                self.work_contact,
                self.energy_removed,
            )
        )

    def step(self, state: State, accepted: int) -> None:
        if accepted % self.every == 0:
            self.record(state)

    def finish(self, state: State) -> dict:
        if not self.rows or self.rows[-1][0] != state.t:
            self.record(state)
        ledger = np.asarray(self.rows)
        total = self.COLUMNS.index("total")
        e0 = ledger[0, total]
        balance = ledger[:, total] - ledger[:, total + 1] + ledger[:, total + 2] - e0
        scale = max(sum(abs(ledger[0, k]) for k in range(1, total)), 1e-300)
        return {
            "columns": list(self.COLUMNS),
            "rows": ledger.tolist(),
            "initial_total": float(e0),
            "final_total": float(ledger[-1, total]),
            "work_contact": float(self.work_contact),
            "dissipated": float(-self.work_contact),
            "energy_removed": float(self.energy_removed),
            "drift": float(balance[-1]),
            "drift_max": float(np.abs(balance).max()),
            "drift_relative": float(np.abs(balance).max() / scale),
            "scale": float(scale),
        }


class Recorder:
    """Snapshots (t, ids, positions (n, 3), velocities (n, 3)) and traces (t, r, v) per
    traced particle id."""

    def __init__(self, scene: Scene):
        self.every = scene.output.snapshot_every
        self.trace_ids = tuple(scene.output.trace)
        self.snapshots: list[tuple] = []
        self.trace_rows: dict[int, list] = {k: [] for k in self.trace_ids}
        # where each traced id sits in the state's arrays, for the ids array it was found
        # in (the arrays are replaced, not edited, when particles are removed)
        self._where_ids: np.ndarray | None = None
        self._where: dict[int, int] = {}

    def start(self, state: State) -> None:
        for pid in self.trace_ids:
            self.trace_rows[pid].append((0.0, *state.R[:, pid], *state.V[:, pid]))

    def _locate(self, ids: np.ndarray) -> dict[int, int]:
        """Index of each traced id still present in ``ids`` (N,): searched (O(N log N))
        only when the ids array changed, so a step costs O(traced), not O(N)."""
        if ids is not self._where_ids or any(
            k >= ids.size or ids[k] != pid for pid, k in self._where.items()
        ):
            order = np.argsort(ids, kind="stable")
            wanted = np.asarray(self.trace_ids, np.int64)
            at = np.minimum(np.searchsorted(ids[order], wanted), max(ids.size - 1, 0))
            self._where = {
                int(pid): int(order[k])
                for pid, k in zip(wanted, at, strict=True)
                if ids.size and ids[order[k]] == pid
            }
            self._where_ids = ids
        return self._where

    def step(self, state: State, accepted: int) -> None:
        if self.every and accepted % self.every == 0:
            self.snapshots.append((state.t, state.ids.copy(), state.R.T.copy(), state.V.T.copy()))
        if self.trace_ids:
            where = self._locate(state.ids)
            for pid in self.trace_ids:
                k = where.get(pid)
                if k is not None:
                    self.trace_rows[pid].append((state.t, *state.R[:, k], *state.V[:, k]))

    def traces(self) -> dict[int, np.ndarray]:
        return {pid: np.asarray(rows) for pid, rows in self.trace_rows.items()}


@dataclass
class FrictionStops:
    """Friction stops of the run: (slide duration in s, steps it took, distance in radii)."""

    stops: list = field(default_factory=list)

    def step(self, impulses: ContactImpulses) -> None:
        if impulses.count:
            self.stops.extend(impulses.stops)
