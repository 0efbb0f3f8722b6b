"""All-pairs near-field kernels for the pair law of docs/model.md §2.

Force on particle i (N particles, positions as three float64 arrays of shape (N,))::

    F_i = sum_{j != i} (alpha1 * d**-beta1 - alpha2 * d**-beta2) * n_ij,
    d = |r_j - r_i|,   n_ij = (r_j - r_i) / d

A positive bracket pulls i towards j. Every pair is evaluated once (Newton's third
law: the pair adds +f to i and -f to j). The force kernels ADD into fx, fy, fz (shape
(N,)); they never zero them. Units are the model's (N for forces, docs/model.md).

Vectorisation notes (checked with ``near_field_b12.inspect_asm``, with
``SOLVER_NO_JIT_CACHE=1`` because inspection is disabled for cached code):

* The inner j loop runs over views ``x[i + 1:]`` with an index starting at 0. With
  ``for j in range(i + 1, n)`` numba's negative-index wrap-around makes the addresses
  non-affine for LLVM ("unsafe indirect dependence") and the loop with the stores
  ``fx[j] -= ...`` stays scalar; from 0, LLVM vectorises it behind runtime alias checks.
* Plain half pairs with one sqrt and one division per pair are then bound by the
  divide/sqrt unit. ``near_field_b12`` therefore sweeps two rows per j pass and
  sends the two pairs of each j to different execution units: row a uses
  sqrt + division, row b a float32 hardware rsqrt estimate refined in float64 with
  FMAs only (:func:`_rsqrt`). Both units then work in parallel.
"""

from __future__ import annotations

import numpy as np

from ..laws import near_field as laws
from .jit import jit, law

_pair_coefficient_b12 = law(laws.pair_coefficient_b12)
_pair_coefficient = law(laws.pair_coefficient)
_term_potential_r2 = law(laws.term_potential_r2)
_augment_coefficient = law(laws.augment_coefficient)
_augment_potential = law(laws.augment_potential)

__all__ = [
    "near_field_b12",
    "near_field_general",
    "near_field_energy",
    "near_field_augment",
    "near_field_augment_energy",
    "near_field_reference",
]


@jit
def _rsqrt(r2):
    """``1 / sqrt(r2)`` in float64 without the divide/sqrt unit.

    The float32 seed compiles to ``vrsqrtps`` plus the one Newton step LLVM adds under
    ``afn``/``arcp`` (about 22 correct bits). One third-order correction in float64,
    ``q <- q * (1 + e/2 + 3 e**2/8)`` with ``e = 1 - r2 q**2``, leaves a relative error
    of order ``e**3 ~ 1e-20``, i.e. float64 round-off.
    Valid while r2 is a normal float32 number, about ``1e-38 < r2 < 3e38`` (separations
    1e-19 .. 1.8e19); outside that range the result is NaN or wrong.
    """
    q = np.float64(np.float32(1.0) / np.sqrt(np.float32(r2)))
    e = 1.0 - r2 * q * q
    return q + q * e * (0.5 + 0.375 * e)


@jit
def _coef_b12_rsqrt(r2, alpha1, alpha2):
    """The coefficient of ``laws.near_field.pair_coefficient_b12`` with u = 1/d from
    :func:`_rsqrt`: s = u**2 (alpha1 - alpha2 u); only multiplications and FMAs (the
    kernel's second execution unit; equal to the law to round-off, tested)."""
    u = _rsqrt(r2)
    return u * u * (alpha1 - alpha2 * u)


@jit
def near_field_b12(x, y, z, alpha1, alpha2, fx, fy, fz):
    """Add the beta1 = 1, beta2 = 2 pair forces to fx, fy, fz (all shape (N,), float64).

    F_i += sum_{j != i} (alpha1 / d - alpha2 / d**2) * (r_j - r_i) / d, in N.

    Trick: rows a = i and b = i + 1 sweep j > i + 1 together (one load and one store
    of x[j], fx[j], ... serves two pairs). Row a's coefficient uses sqrt + division,
    row b's a float32 rsqrt seed plus an FMA-only float64 refinement, so the
    divide/sqrt unit and the FMA units share the work. Full double accuracy for
    separations between about 1e-19 and 1e19 (float32 range of d**2, see _rsqrt).
    """
    n = x.shape[0]
    for i in range(0, n - 1, 2):
        xa = x[i]
        ya = y[i]
        za = z[i]
        xb = x[i + 1]
        yb = y[i + 1]
        zb = z[i + 1]
        # the pair (a, b) itself
        dx = xb - xa
        dy = yb - ya
        dz = zb - za
        s = _pair_coefficient_b12(dx * dx + dy * dy + dz * dz, alpha1, alpha2)
        gax = s * dx
        gay = s * dy
        gaz = s * dz
        gbx = -gax
        gby = -gay
        gbz = -gaz
        # views from 0: non-negative indices, so LLVM vectorises (module docstring)
        xs = x[i + 2 :]
        ys = y[i + 2 :]
        zs = z[i + 2 :]
        fxs = fx[i + 2 :]
        fys = fy[i + 2 :]
        fzs = fz[i + 2 :]
        for k in range(xs.shape[0]):
            xj = xs[k]
            yj = ys[k]
            zj = zs[k]
            dxa = xj - xa
            dya = yj - ya
            dza = zj - za
            dxb = xj - xb
            dyb = yj - yb
            dzb = zj - zb
            sa = _pair_coefficient_b12(dxa * dxa + dya * dya + dza * dza, alpha1, alpha2)
            sb = _coef_b12_rsqrt(dxb * dxb + dyb * dyb + dzb * dzb, alpha1, alpha2)
            gax += sa * dxa
            gay += sa * dya
            gaz += sa * dza
            gbx += sb * dxb
            gby += sb * dyb
            gbz += sb * dzb
            fxs[k] -= sa * dxa + sb * dxb
            fys[k] -= sa * dya + sb * dyb
            fzs[k] -= sa * dza + sb * dzb
        fx[i] += gax
        fy[i] += gay
        fz[i] += gaz
        fx[i + 1] += gbx
        fy[i + 1] += gby
        fz[i + 1] += gbz
    # for odd N the last row has no partner j > i left: all its pairs are done


@jit
def near_field_general(x, y, z, alpha1, beta1, alpha2, beta2, fx, fy, fz):
    """Add the pair forces for any real exponents to fx, fy, fz (shape (N,), float64).

    F_i += sum_{j != i} (alpha1 d**-beta1 - alpha2 d**-beta2) (r_j - r_i) / d, in N;
    computed as (alpha1 r2**p1 - alpha2 r2**p2) (r_j - r_i) with p = -(beta + 1) / 2,
    two ``pow`` per pair (10-20x slower than near_field_b12). Half pairs.
    """
    n = x.shape[0]
    for i in range(n):
        xi = x[i]
        yi = y[i]
        zi = z[i]
        gx = 0.0
        gy = 0.0
        gz = 0.0
        xs = x[i + 1 :]
        ys = y[i + 1 :]
        zs = z[i + 1 :]
        fxs = fx[i + 1 :]
        fys = fy[i + 1 :]
        fzs = fz[i + 1 :]
        for k in range(xs.shape[0]):
            dx = xs[k] - xi
            dy = ys[k] - yi
            dz = zs[k] - zi
            r2 = dx * dx + dy * dy + dz * dz
            s = _pair_coefficient(r2, alpha1, beta1, alpha2, beta2)
            gx += s * dx
            gy += s * dy
            gz += s * dz
            fxs[k] -= s * dx
            fys[k] -= s * dy
            fzs[k] -= s * dz
        fx[i] += gx
        fy[i] += gy
        fz[i] += gz


@jit
def near_field_energy(x, y, z, alpha1, beta1, alpha2, beta2):
    """Total pair potential U (each pair once), so that F_i = -grad_i U.

    U = sum_{i<j} [phi(d; alpha1, beta1) - phi(d; alpha2, beta2)] with
    phi = alpha d**(1-beta)/(1-beta), or alpha ln d for beta == 1 (energy units: N
    times the length unit). Positions shape (N,) each.
    """
    n = x.shape[0]
    total = 0.0
    for i in range(n):
        xi = x[i]
        yi = y[i]
        zi = z[i]
        xs = x[i + 1 :]
        ys = y[i + 1 :]
        zs = z[i + 1 :]
        for k in range(xs.shape[0]):
            dx = xs[k] - xi
            dy = ys[k] - yi
            dz = zs[k] - zi
            r2 = dx * dx + dy * dy + dz * dz
            total += _term_potential_r2(r2, alpha1, beta1) - _term_potential_r2(r2, alpha2, beta2)
    return total


@jit
def near_field_augment(x, y, z, radius, alpha_a, beta_a, delta_a, fx, fy, fz):
    """Add the short-range augmentation alpha_a d**beta_a n_ij to i (and minus it to j)
    for every pair with d <= (radius[i] + radius[j]) * delta_a. All arrays shape (N,).

    Off by default in the model; a branch per pair (not vectorised).
    """
    n = x.shape[0]
    for i in range(n):
        xi = x[i]
        yi = y[i]
        zi = z[i]
        ri = radius[i]
        for j in range(i + 1, n):
            dx = x[j] - xi
            dy = y[j] - yi
            dz = z[j] - zi
            d = np.sqrt(dx * dx + dy * dy + dz * dz)
            if d <= (ri + radius[j]) * delta_a:
                s = _augment_coefficient(d, alpha_a, beta_a)
                fx[i] += s * dx
                fy[i] += s * dy
                fz[i] += s * dz
                fx[j] -= s * dx
                fy[j] -= s * dy
                fz[j] -= s * dz


@jit
def near_field_augment_energy(x, y, z, radius, alpha_a, beta_a, delta_a):
    """Stored energy (J) of the augmentation, each pair within its range once
    (``laws.near_field.augment_potential``, zero at the range)."""
    n = x.shape[0]
    total = 0.0
    for i in range(n):
        for j in range(i + 1, n):
            d = np.sqrt((x[j] - x[i]) ** 2 + (y[j] - y[i]) ** 2 + (z[j] - z[i]) ** 2)
            total += _augment_potential(d, (radius[i] + radius[j]) * delta_a, alpha_a, beta_a)
    return total


def near_field_reference(positions, alpha1, beta1, alpha2, beta2):
    """Slow, readable NumPy reference: forces of shape (N, 3) for positions (N, 3).

    N x N x 3 broadcasting with ``**``; memory ~ 3 * 24 N**2 bytes (N = 4000: ~1 GB).
    """
    p = np.asarray(positions, dtype=np.float64)
    diff = p[np.newaxis, :, :] - p[:, np.newaxis, :]  # diff[i, j] = r_j - r_i
    d = np.sqrt((diff**2).sum(axis=-1))
    np.fill_diagonal(d, 1.0)  # no self pair; avoids 0 ** -beta
    magnitude = alpha1 * d**-beta1 - alpha2 * d**-beta2
    np.fill_diagonal(magnitude, 0.0)
    return ((magnitude / d)[:, :, np.newaxis] * diff).sum(axis=1)
