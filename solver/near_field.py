"""The near-field force as a term of the force sum: direct pair sum or tree [docs/model.md §2.1, 2.6].

:func:`near_field_force` returns a :class:`NearFieldForce` for a scene and particle set:
callable as a term force ``force(R, V, mask, F)`` (adds the pair forces (3, N) in N to
F), with its own stored energy (``energy(state)``, J, by the same method, so a large
droplet's ledger does not fall back on the O(N^2) sum) and ``info``, the record of what
was run: the method, theta, and for the tree the relative force error measured on a
sample of particles against the exact sum (``error_median``, ``error_p99``) and the net
force per particle (the tree is not exactly antisymmetric).

``auto`` takes the direct sum below :data:`TREE_CROSSOVER_N` particles and otherwise the
tree, with theta lowered from :data:`AUTO_THETA_START` by 0.8 per try until the measured
error meets :data:`TARGET_MEDIAN` and :data:`TARGET_P99`.
"""

from __future__ import annotations

import numpy as np

from .kernels import near_field as nf
from .kernels import tree
from .scene import Scene
from .state import State

#: particles above which the tree is faster than the direct sum at the theta of a 1e-3
#: median error (``python -m solver.bench_tree``, CPU time on this project's 2-core
#: machines: equal at N ~ 1900, 3.5x faster at 10^4, 25x at 10^5)
TREE_CROSSOVER_N = 2000
AUTO_THETA_START = 0.6
AUTO_THETA_MIN = 0.05
TARGET_MEDIAN = 1e-3
TARGET_P99 = 1e-2
#: particles whose exact force is computed to estimate the tree's error (O(M N))
ERROR_SAMPLE = 256


def error_estimate(R: np.ndarray, F_tree: np.ndarray, law, sample: int = ERROR_SAMPLE, seed: int = 0) -> dict:
    """Relative force error of ``F_tree`` (3, N) against the exact pair sum at positions
    R (3, N), on ``sample`` particles drawn without replacement (all when N is smaller):
    median and 99th percentile of |F_tree - F| / |F|, and the net force |sum F_tree| / N
    relative to the median |F| (zero for an exact sum, by Newton's third law)."""
    n = R.shape[1]
    rng = np.random.default_rng(seed)
    idx = np.sort(rng.choice(n, size=min(sample, n), replace=False)).astype(np.int64)
    exact = np.zeros((3, idx.size))
    tree.direct_forces_of(idx, R[0], R[1], R[2], law.alpha1, law.beta1, law.alpha2, law.beta2, *exact)
    size = np.linalg.norm(exact, axis=0)
    rel = np.linalg.norm(F_tree[:, idx] - exact, axis=0) / np.where(size > 0.0, size, 1.0)
    typical = float(np.median(size)) if size.size else 0.0
    net = float(np.linalg.norm(F_tree.sum(axis=1))) / max(n, 1)
    return {
        "error_median": float(np.median(rel)),
        "error_p99": float(np.percentile(rel, 99)),
        "error_max": float(rel.max()),
        "error_sample": int(idx.size),
        "net_force_per_particle": net / typical if typical > 0.0 else 0.0,
    }


class NearFieldForce:
    """The pair law summed over all pairs by ``method`` ("direct" or "tree"); see the
    module docstring. ``theta`` is used by the tree only."""

    def __init__(self, scene: Scene, state: State, method: str, theta: float, chosen_by: str):
        law = scene.near_field
        self.law = law
        self.b12 = law.beta1 == 1.0 and law.beta2 == 2.0
        self.method = "direct" if method == "tree" and theta == 0.0 else method
        self.theta = theta if self.method == "tree" else 0.0
        a_max = float(state.radius.max()) if state.count else 0.0
        self.direct_within = law.direct_within * a_max
        self.leaf_size = int(law.leaf_size)
        self.info: dict = {"method": self.method, "chosen_by": chosen_by, "particles": state.count}
        if self.method == "tree":
            self.info.update(
                {"theta": self.theta, "direct_within_radii": law.direct_within, "leaf_size": self.leaf_size}
            )

    def __call__(self, R: np.ndarray, V: np.ndarray, mask: np.ndarray, F: np.ndarray) -> None:
        law = self.law
        if self.method == "direct":
            if self.b12:
                nf.near_field_b12(R[0], R[1], R[2], law.alpha1, law.alpha2, F[0], F[1], F[2])
            else:
                nf.near_field_general(
                    R[0], R[1], R[2], law.alpha1, law.beta1, law.alpha2, law.beta2, F[0], F[1], F[2]
                )
        elif R.shape[1] > 1:
            self.interactions = self._tree(R, F)

    def _tree(self, R: np.ndarray, F: np.ndarray) -> tuple[int, int]:
        law = self.law
        return tree.tree_forces(
            R[0], R[1], R[2], law.alpha1, law.beta1, law.alpha2, law.beta2,
            self.theta, self.direct_within, self.leaf_size, *F,
        )  # fmt: skip

    def energy(self, state: State) -> float:
        """Stored pair energy (J), each pair once, by this force's method."""
        law = self.law
        R = state.R
        if self.method == "direct" or state.count < 2:
            return float(nf.near_field_energy(R[0], R[1], R[2], law.alpha1, law.beta1, law.alpha2, law.beta2))
        return float(
            tree.tree_potential(
                R[0],
                R[1],
                R[2],
                law.alpha1,
                law.beta1,
                law.alpha2,
                law.beta2,
                self.theta,
                self.direct_within,
                self.leaf_size,
            )
        )

    def measure(self, R: np.ndarray, key: str = "") -> dict:
        """The tree's error at positions R (3, N), recorded in ``info`` (keys prefixed
        with ``key``: "" at the start, "final_" at the end of a run)."""
        if self.method != "tree":
            return {}
        F = np.zeros_like(R)
        self._tree(R, F)
        found = error_estimate(R, F, self.law)
        self.info.update({key + name: value for name, value in found.items()})
        return found


def near_field_force(scene: Scene, state: State) -> NearFieldForce:
    """The near-field term of ``scene`` for ``state``'s particles, its method resolved
    (auto: chosen here, theta calibrated on the starting positions)."""
    law = scene.near_field
    if law.method == "direct" or (law.method == "auto" and state.count < TREE_CROSSOVER_N):
        chosen = "scene" if law.method == "direct" else f"auto: N < {TREE_CROSSOVER_N}"
        return NearFieldForce(scene, state, "direct", 0.0, chosen)
    if law.method == "tree":
        force = NearFieldForce(scene, state, "tree", law.theta, "scene")
        force.measure(state.R)
        return force
    theta = AUTO_THETA_START
    while True:
        force = NearFieldForce(scene, state, "tree", theta, f"auto: N >= {TREE_CROSSOVER_N}")
        found = force.measure(state.R)
        met = found["error_median"] <= TARGET_MEDIAN and found["error_p99"] <= TARGET_P99
        if met or theta <= AUTO_THETA_MIN:
            force.info["targets"] = {"error_median": TARGET_MEDIAN, "error_p99": TARGET_P99}
            return force
        theta *= 0.8
