"""Step-size control [docs/model.md §4]: the step factor Phi_K, accept or reject, floors.

Fixed-step methods take dt0 every step (the last one shortened to end at the duration).
The adaptive phi-rule grows and shrinks the step with Phi_K:

* ``consistent`` (default): (TOL/err_1)^(1/(p(K_d-1))) / (err_K/err_1)^(1/(p(K-1))),
  clipped to [0.5, growth_max] after an acceptance and to [0.1, reject_shrink] after a
  rejection; K = 1 (the predictor was already converged) grows by growth_max. The
  exponents are those consistent with err_1 = 1 and geometric contraction.
* ``paper``: exponents 1/(p K_d) and 1/(p K) as printed, unclipped (dt_max bounds it),
  except that a rejection shrinks by at least 5 % (else a stalled err retries the same
  step forever).

A rejection past ``max_rejections`` in a row, or a step below ``dt_min``, ends the run
with a :class:`SimulationError` saying when and why.

Physical step limits (``integrator.step_limits``, adaptive phi-rule only, docs/model.md §10):
the controller watches only the fixed point, so on top of it an accepted attempt must
not move a closing contact by more than ``closing_displacement`` radii relative to its
partner (dt <= closing_displacement / max(c / a)), and a friction stop must take the
steps the coarse-step warning asks for (dt <= T_stop / N: N = 20 for second-order
methods, 400 for first-order ones, fewer for a short slide whose distance error is then
below ``slide_tolerance`` radii; ``kernels.friction.stop_steps``). An attempt past a limit is retried
at the limit; after an acceptance the next step starts at most at it.
"""

from __future__ import annotations

import math

from ..scene import Integrator
from .base import SimulationError

#: a step retried at (or continued after) a physical limit starts at this fraction of it
LIMIT_MARGIN = 0.8


def step_factor(g: Integrator, K: int, err_1: float, err_K: float, converged: bool) -> float:
    """Phi_K of docs/model.md §4: the next step (accepted) or the retry (rejected) over dt."""
    p, kd = g.p, g.k_desired
    if not (math.isfinite(err_K) and math.isfinite(err_1)) or err_1 <= 0.0:
        return g.growth_max if converged else min(0.1, g.reject_shrink)
    if g.step_law == "paper":
        if err_K <= 0.0:
            return math.inf
        factor = (g.tol / err_1) ** (1.0 / (p * kd)) / (err_K / err_1) ** (1.0 / (p * K))
        return factor if converged else min(factor, 0.95)
    if K == 1 or err_K <= 0.0:
        factor = g.growth_max
    else:
        factor = (g.tol / err_1) ** (1.0 / (p * (kd - 1))) / (err_K / err_1) ** (1.0 / (p * (K - 1)))
    if converged:
        return min(max(factor, 0.5), g.growth_max)
    return min(max(factor, 0.1), g.reject_shrink)


class StepControl:
    """The step size of the next attempt and the verdict on the last one.

    ``next_dt(remaining)``: the attempt's step; ``verdict(attempt, where)``: True to
    accept (and the next step is set), False to retry smaller; raises
    :class:`SimulationError` when the step collapses. ``rejected``, ``rejections_in_row``
    count rejections.
    """

    def __init__(self, g: Integrator, adaptive: bool, base_dt: float | None = None, order: int = 2):
        self.g = g
        self.adaptive = adaptive
        self.base_dt = g.dt0 if base_dt is None else base_dt
        self.dt = g.dt0
        self.rejected = 0
        self.rejections_in_row = 0
        #: attempts retried at a physical step limit, and accepted steps the limits shortened
        self.limited = 0
        self.limited_steps = 0
        self.limits_on = adaptive and g.step_limits

    def physical_limit(self, closing_rate: float, slide_dt: float) -> float:
        """The largest step the physical limits allow for an attempt's contacts (s)."""
        if not self.limits_on:
            return math.inf
        limit = slide_dt
        if closing_rate > 0.0:
            limit = min(limit, self.g.closing_displacement / closing_rate)
        return max(limit, self.g.dt_min)

    def next_dt(self, remaining: float, limit: float = math.inf) -> float:
        """The next attempt's step: the controller's (adaptive) or the fixed base step,
        at most ``limit`` (a physical step limit) and the time remaining."""
        dt = min(self.dt if self.adaptive else self.base_dt, limit, remaining)
        if remaining - dt < 1e-9 * dt:
            dt = remaining
        return dt

    def verdict(
        self,
        dt: float,
        K: int,
        err_1: float,
        err: float,
        converged: bool,
        where: str,
        limit: float = math.inf,
    ) -> bool:
        g = self.g
        if not self.adaptive:
            return True
        if converged and dt > limit * (1.0 + 1e-9):
            # past a physical limit: retry below it (not a convergence failure); the margin
            # because the shorter attempt's contacts set a limit of their own
            self.limited += 1
            self.dt = LIMIT_MARGIN * limit
            return False
        if converged:
            factor = step_factor(g, K, err_1, err, True)
            # a step shortened to end at the duration says nothing about the next one
            if dt >= self.dt * (1.0 - 1e-12):
                self.dt = min(g.dt_max, factor * dt)
            if self.dt > LIMIT_MARGIN * limit:
                self.dt = LIMIT_MARGIN * limit  # the contacts that set it are still there next step
                self.limited_steps += 1
            self.rejections_in_row = 0
            return True
        self.rejected += 1
        self.rejections_in_row += 1
        self.dt = step_factor(g, K, err_1, err, False) * dt
        if self.rejections_in_row > g.max_rejections:
            raise SimulationError(
                f"{where}: {self.rejections_in_row} step rejections in a row "
                f"(last err = {err:.3g}, dt = {dt:.3g} s)"
            )
        if self.dt < g.dt_min:
            raise SimulationError(
                f"{where}: the step size fell to {self.dt:.3g} s, below "
                f"integrator.dt_min = {g.dt_min:g} s (fixed-point iteration err = {err:.3g})"
            )
        return False
