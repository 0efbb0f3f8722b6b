"""What a contact remembers from one accepted step to the next [docs/model.md §3].

Contacts are keyed by the pair's particle ids (stable across removals):
key = id_i * base + id_j, with id_j = base - 1 for the wall. The memory is kept sorted
by key so a step's contacts find theirs by binary search.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..state import State


@dataclass
class ContactMemory:
    """Per remembered contact (sorted by key): the frozen approach speed (m/s, 0 if
    none), the friction state (1 sliding, 0 stuck, -1 unloaded), when its slide began
    (s), how many steps it has lasted and how far it has slipped (m), and its load
    impulses (N s) with the step they were computed for (``dt``), for warm starts."""

    keys: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    approach: np.ndarray = field(default_factory=lambda: np.zeros(0))
    sliding: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    slide_start: np.ndarray = field(default_factory=lambda: np.zeros(0))
    slide_steps: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    slide_distance: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pn_load: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pt_load: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)))
    dt: float = 1.0


def contact_keys(state: State, ci: np.ndarray, cj: np.ndarray, base: int) -> np.ndarray:
    """Stable keys (M,) of contacts (ci, cj); ``base`` exceeds every particle id."""
    partner = np.where(cj >= 0, state.ids[np.maximum(cj, 0)], base - 1)
    return state.ids[ci] * base + partner


def lookup(sorted_keys: np.ndarray, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(found, index) of ``keys`` in ``sorted_keys`` (sorted; re-sorted here if not)."""
    if sorted_keys.size == 0:
        return np.zeros(keys.size, np.bool_), np.zeros(keys.size, np.int64)
    order = np.argsort(sorted_keys, kind="stable") if np.any(np.diff(sorted_keys) < 0) else None
    base = sorted_keys if order is None else sorted_keys[order]
    pos = np.minimum(np.searchsorted(base, keys), base.size - 1)
    found = base[pos] == keys
    return found, (pos if order is None else order[pos])


@dataclass(frozen=True)
class Recall:
    """The remembered values of a step's contacts: ``get(values, default)`` gives, per
    contact, the remembered value where the memory knows the contact, else ``default``."""

    found: np.ndarray
    index: np.ndarray
    empty: bool

    @classmethod
    def of(cls, memory: ContactMemory, keys: np.ndarray) -> Recall:
        found, index = lookup(memory.keys, keys)
        return cls(found=found, index=index, empty=memory.keys.size == 0)

    def get(self, values: np.ndarray, default) -> np.ndarray:
        if self.empty:
            return np.full(self.found.size, default)
        return np.where(self.found, values[self.index], default)
