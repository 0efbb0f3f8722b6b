"""Particle state and its initial generation [docs/model.md §1, 7].

Shapes: R, V are (3, N) float64 (rows x, y, z), radius, mass, inv_mass and
charge (N,), ids (N,) int64 the particle's index in the scene as generated
(stable across removals, which compact the arrays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernels.jit import jit
from .scene import Scene, SceneError


@dataclass
class State:
    R: np.ndarray
    V: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    charge: np.ndarray
    ids: np.ndarray
    spring_i: np.ndarray
    spring_j: np.ndarray
    spring_rest: np.ndarray
    t: float = 0.0

    @property
    def count(self) -> int:
        return int(self.radius.size)

    def keep(self, keep: np.ndarray) -> None:
        """Drop the particles where ``keep`` is False (and springs that touch them)."""
        new_index = np.cumsum(keep) - 1
        if self.spring_i.size:
            alive = keep[self.spring_i] & keep[self.spring_j]
            self.spring_i = new_index[self.spring_i[alive]].astype(np.int64)
            self.spring_j = new_index[self.spring_j[alive]].astype(np.int64)
            self.spring_rest = self.spring_rest[alive]
        self.R = np.ascontiguousarray(self.R[:, keep])
        self.V = np.ascontiguousarray(self.V[:, keep])
        for name in ("radius", "mass", "inv_mass", "charge", "ids"):
            setattr(self, name, np.ascontiguousarray(getattr(self, name)[keep]))


@jit
def _rsa_place(candidates, radius, placed, count):
    """Add candidates that overlap no placed sphere; returns the new count."""
    limit = (2.0 * radius) ** 2
    for k in range(candidates.shape[0]):
        if count == placed.shape[0]:
            break
        x = candidates[k, 0]
        y = candidates[k, 1]
        z = candidates[k, 2]
        ok = True
        for m in range(count):
            d2 = (placed[m, 0] - x) ** 2 + (placed[m, 1] - y) ** 2 + (placed[m, 2] - z) ** 2
            if d2 < limit:
                ok = False
                break
        if ok:
            placed[count, 0] = x
            placed[count, 1] = y
            placed[count, 2] = z
            count += 1
    return count


def random_sequential_addition(
    count: int, radius: float, sphere_radius: float, center, seed: int, max_attempts: int
) -> np.ndarray:
    """``count`` non-overlapping sphere centres (count, 3) inside a sphere (fully inside).

    Uniform candidates in the ball of radius sphere_radius - radius, accepted when they
    overlap no sphere placed before (random sequential addition), seeded.
    """
    rng = np.random.default_rng(seed)
    placed = np.empty((count, 3))
    done = 0
    tried = 0
    reach = sphere_radius - radius
    while done < count and tried < max_attempts:
        batch = min(max(4 * (count - done), 256), max_attempts - tried)
        direction = rng.normal(size=(batch, 3))
        direction /= np.linalg.norm(direction, axis=1)[:, None]
        points = direction * (reach * rng.random(batch) ** (1.0 / 3.0))[:, None]
        done = _rsa_place(points, radius, placed, done)
        tried += batch
    if done < count:
        raise SceneError(
            f"scene key 'particles.count' = {count}: random sequential addition placed only "
            f"{done} spheres of radius {radius:g} in a sphere of radius {sphere_radius:g} after "
            f"{tried} attempts; allowed: fewer or smaller particles, a larger sphere_radius "
            f"or more particles.max_attempts"
        )
    return placed + np.asarray(center)[None, :]


@jit
def _first_overlap(P, radius):
    n = P.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            d = math.sqrt((P[i, 0] - P[j, 0]) ** 2 + (P[i, 1] - P[j, 1]) ** 2 + (P[i, 2] - P[j, 2]) ** 2)
            if d < radius[i] + radius[j] - 1e-12 * (radius[i] + radius[j]):
                return i, j, d
    return -1, -1, 0.0


def initial_state(scene: Scene) -> State:
    """Generate the particles of a scene; overlapping explicit lists are refused."""
    p = scene.particles
    if p.generator == "rsa-sphere":
        n = p.count
        positions = random_sequential_addition(
            n, p.radius, p.sphere_radius, p.center, scene.seed, p.max_attempts
        )
        radius = np.full(n, p.radius)
        charge = np.full(n, p.charge)
        velocities = np.tile(np.asarray(p.velocity, float), (n, 1))
    else:
        positions = np.asarray(p.positions, float)
        n = positions.shape[0]
        radius = np.asarray(p.radii, float) if p.radii else np.full(n, p.radius)
        charge = np.asarray(p.charges, float) if p.charges else np.full(n, p.charge)
        velocities = (
            np.asarray(p.velocities, float)
            if p.velocities
            else np.tile(np.asarray(p.velocity, float), (n, 1))
        )
        i, j, d = _first_overlap(positions, radius)
        if i >= 0:
            raise SceneError(
                f"scene key 'particles.positions' = particles {i} and {j}: they overlap "
                f"(distance {d:g} < {radius[i] + radius[j]:g}); allowed: non-overlapping spheres"
            )
    mass = p.density * 4.0 / 3.0 * math.pi * radius**3
    R = np.ascontiguousarray(positions.T)
    if scene.spring is not None:
        pairs = np.asarray(scene.spring.pairs, np.int64).reshape(-1, 2)
        si, sj = pairs[:, 0].copy(), pairs[:, 1].copy()
        if scene.spring.rest_length is None:
            rest = np.linalg.norm(R[:, sj] - R[:, si], axis=0)
        else:
            rest = np.full(si.size, scene.spring.rest_length)
    else:
        si = sj = np.zeros(0, np.int64)
        rest = np.zeros(0)
    return State(
        R=R,
        V=np.ascontiguousarray(velocities.T),
        radius=radius,
        mass=mass,
        inv_mass=1.0 / mass,
        charge=charge,
        ids=np.arange(n, dtype=np.int64),
        spring_i=si,
        spring_j=sj,
        spring_rest=rest,
    )
