"""The step loop: one fixed, readable order per step [MODEL.md 3, 4, 5].

Every step, from the accepted state (t, R, V) with its smooth force F^L:

1. contacts from the start state (collide, then stream): impulses J_imp, J_load;
2. the integrator's update (phi-rule with fixed-point iteration, or an explicit
   scheme), with J_imp streaming and J_load entering like a force;
3. accept or reject (adaptive phi-rule only: the step-size control of MODEL.md 4);
4. on acceptance: commit the contact memory, the energy ledger's contact work,
   remove particles that left the window, record statistics, traces, snapshots;
   evaluate F at the new state for the next step.

A run stops with status ``done`` at the scene's duration, ``timeout`` past its
budget, or ``failed`` (NaN, Dt below its floor, too many rejections in a row, a
fixed-step iteration that does not converge) with a message saying when and why;
whatever was computed is kept in the :class:`RunResult`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .assemble import ForceModel
from .contacts import ContactSolver, ContactStep
from .fom import deposited_mask, figures_of_merit
from .kernels import body
from .kernels import integrate as ki
from .kernels.detection import overlap_stats
from .scene import Scene
from .state import State, initial_state

EPS = np.finfo(float).eps
#: floor of the error measure's denominator, per particle, in units of its radius
ERROR_FLOOR = 1.0e-3


class SimulationError(RuntimeError):
    """A run that cannot go on (divergence, step collapse); the message says when and why."""


@dataclass
class StepStats:
    accepted: int = 0
    rejected: int = 0
    iterations: int = 0
    attempts: int = 0
    force_evaluations: int = 0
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
    rejections_in_row: int = 0

    def summary(self) -> dict[str, Any]:
        dts = np.asarray(self.dt_history) if self.dt_history else np.zeros(1)
        logs = np.log10(dts[dts > 0]) if np.any(dts > 0) else np.zeros(1)
        hist, edges = np.histogram(logs, bins=12, range=(float(logs.min()) - 0.01, float(logs.max()) + 0.01))
        return {
            "accepted": self.accepted,
            "rejected": self.rejected,
            "attempts": self.attempts,
            "iterations": self.iterations,
            "iterations_mean": self.iterations / max(self.attempts, 1),
            "iterations_per_step": self.iterations / max(self.accepted, 1),
            "force_evaluations": self.force_evaluations,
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


@dataclass
class RunResult:
    """Everything a run produced. Arrays: positions/velocities (n, 3) for the remaining
    particles (``ids`` their scene indices); ``removed_ids`` the ones that left."""

    scene: Scene
    status: str
    message: str
    t: float
    positions: np.ndarray
    velocities: np.ndarray
    radii: np.ndarray
    masses: np.ndarray
    ids: np.ndarray
    removed_ids: np.ndarray
    fom: dict
    fom_deposited: dict
    steps: dict
    ledger: dict
    overlap: dict
    timing: dict
    warnings: list
    analysis: dict
    wall_time_s: float
    snapshots: list = field(default_factory=list)
    traces: dict = field(default_factory=dict)
    dt_series: np.ndarray = field(default_factory=lambda: np.zeros(0))
    complete: bool = True

    def to_json(self) -> dict:
        """A JSON-ready summary (what ``solver run --json`` prints)."""
        return _jsonable({
            "scene": self.scene.name, "status": self.status, "message": self.message,
            "complete": self.complete, "t": self.t, "fom": self.fom,
            "fom_deposited": self.fom_deposited, "steps": self.steps, "ledger": self.ledger,
            "overlap": self.overlap, "timing": self.timing, "warnings": self.warnings,
            "analysis": self.analysis, "wall_time_s": self.wall_time_s,
        })


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    return value


class Progress:
    """A one-line progress bar on stderr (time, steps, Dt), only on a terminal."""

    def __init__(self, duration: float, enabled: bool):
        self.duration = duration
        self.enabled = enabled and sys.stderr.isatty()
        self.start = time.perf_counter()
        self.last = 0.0
        self.shown = False

    def update(self, t: float, steps: int, dt: float) -> None:
        if not self.enabled:
            return
        now = time.perf_counter() - self.start
        if now < 2.0 or now - self.last < 0.25:
            return
        self.last = now
        frac = min(t / self.duration, 1.0)
        bar = "#" * int(30 * frac)
        sys.stderr.write(f"\r[{bar:<30}] t={t:.4g}/{self.duration:g} s  steps={steps}  "
                         f"dt={dt:.2e}  {now:.0f}s ")
        sys.stderr.flush()
        self.shown = True

    def close(self) -> None:
        if self.shown:
            sys.stderr.write("\n")


class Simulation:
    """One run of a scene: ``Simulation(scene).run()`` returns a :class:`RunResult`."""

    def __init__(self, scene: Scene, progress: bool = False):
        self.scene = scene
        self.state: State = initial_state(scene)
        self.initial_count = self.state.count
        g = scene.integrator
        self.method = g.method
        self.phi = 0.0 if g.method == "euler" else g.phi
        self.forces = ForceModel(scene, self.state)
        # Boris turns v about B itself: its force model leaves the magnetic term out.
        self.magnetic = scene.field is not None and any(scene.field.B)
        if self.method == "boris" and self.magnetic:
            self.forces = ForceModel(scene, self.state, skip_magnetic=True)
        self.contacts = ContactSolver(scene, self.state) if scene.contact is not None and (
            scene.contact.particles or (scene.wall is not None and scene.contact.wall)) else None
        self.stats = StepStats()
        self.progress = Progress(scene.duration, progress)
        self.warnings: list[str] = []
        self.work_contact = 0.0
        self.energy_removed = 0.0
        self.ledger_rows: list[tuple] = []
        self.removed_ids: list[int] = []
        self.snapshots: list[tuple] = []
        self.trace_ids = tuple(scene.output.trace)
        self.trace_rows: dict[int, list] = {k: [] for k in self.trace_ids}
        self.slide_stops: list[tuple[float, int]] = []
        self.dt = g.dt0
        self.mask = np.ones(self.state.count)
        self.mask_new = np.ones(self.state.count)
        self.F = np.zeros_like(self.state.R)

    # ------------------------------------------------------------------ helpers
    def _evaluate(self, R, V, mask, F) -> None:
        self.forces.evaluate(R, V, mask, F)
        self.stats.force_evaluations += 1

    def _start_force(self) -> None:
        st = self.state
        self.forces.field_mask(st.R, self.mask)
        self._evaluate(st.R, st.V, self.mask, self.F)

    def _contacts(self, dt: float) -> ContactStep:
        st = self.state
        if self.contacts is None:
            z = np.zeros_like(st.R)
            return ContactStep(J_imp=z, J_load=z)
        phi = 0.5 if self.method in ("verlet", "boris") else self.phi
        return self.contacts.solve(st, self.F * st.inv_mass, dt, st.t, phi)

    def _fail(self, why: str) -> SimulationError:
        return SimulationError(f"t = {self.state.t:.6g} s, step {self.stats.accepted + 1}: {why}")

    # ------------------------------------------------------------------ phi-rule
    def _attempt_phi(self, dt: float, adaptive: bool):
        """One attempt of the phi-rule at step dt: (R, V, V_jump, cstep, K, err_1, err_K, converged)."""
        st = self.state
        g = self.scene.integrator
        phi = self.phi
        inv_m = st.inv_mass
        cstep = self._contacts(dt)
        if g.impulse_entry == "split":
            V_stream = st.V + cstep.J_imp * inv_m
            W = V_stream + cstep.J_load * inv_m
        else:
            V_stream = st.V
            W = st.V + (cstep.J_imp + cstep.J_load) * inv_m
        V_jump = V_stream if g.impulse_entry == "split" else W  # the velocity right after the jump
        R_new = np.empty_like(st.R)
        V_new = np.empty_like(st.V)
        if phi == 0.0 or g.predictor == "explicit":
            V_k = W + dt * self.F * inv_m
            R_k = st.R + dt * (phi * V_k + (1.0 - phi) * V_stream)
        else:
            V_k = st.V.copy()
            R_k = st.R.copy()
        if phi == 0.0:
            return R_k, V_k, V_jump, cstep, 1, 0.0, 0.0, True
        mask = self.mask_new
        self.forces.field_mask(R_k, mask)
        F_k = np.empty_like(self.F)
        floor = ERROR_FLOOR * float(st.radius.sum())
        k_max = g.k_desired if adaptive else g.max_iterations
        err_1 = err = math.nan
        history = []
        changes = []
        for K in range(1, k_max + 1):
            if g.field_edge == "iterate" and K > 1:
                self.forces.field_mask(R_k, mask)
            self._evaluate(R_k, V_k, mask, F_k)
            change, travel, scale = ki.phi_update(st.R, V_stream, W, self.F, F_k, inv_m, dt, phi, R_k,
                                                  R_new, V_new)
            self.stats.iterations += 1
            err = change / max(travel, floor)
            history.append(err)
            changes.append(change)
            R_k, R_new = R_new, R_k
            V_k, V_new = V_new, V_k
            if K == 1:
                err_1 = err
            if not math.isfinite(err):
                if not adaptive:
                    break
                return R_k, V_k, V_jump, cstep, K, err_1, err, False
            if err <= g.tol or change <= 16.0 * EPS * (scale + travel):
                return R_k, V_k, V_jump, cstep, K, err_1, err, True
            if adaptive and K >= 2 and err > 1e3 * max(err_1, 1e-300):
                return R_k, V_k, V_jump, cstep, K, err_1, err, False
            # diverging: the differences between iterates grow three times in a row (err_K
            # itself can oscillate: its denominator |r^K - r^L| turns with a gyrating iterate)
            if not adaptive and K >= 4 and changes[-1] > changes[-2] > changes[-3] > changes[-4]:
                break
        if not adaptive:
            rate = changes[-1] / changes[-2] if len(changes) > 1 and changes[-2] > 0 else math.nan
            raise self._fail(
                f"fixed-step implicit iteration did not converge at dt = {dt:.4g} s after "
                f"{len(history)} iterations (err = {history[-1]:.3g} > tol = {g.tol:g}, contraction "
                f"ratio {rate:.3g} of successive iterate differences); the fixed point contracts only when "
                f"(phi dt)^2 |dF/dr|/m < 1 and phi dt |q B|/m < 1: use a smaller dt or 'adaptive-phi'")
        return R_k, V_k, V_jump, cstep, k_max, err_1, err, False

    def _step_factor(self, K: int, err_1: float, err_K: float, converged: bool) -> float:
        """Phi_K of MODEL.md 4: the next step (accepted) or the retry (rejected) over dt.

        ``consistent``: (TOL/err_1)^(1/(p(K_d-1))) / (err_K/err_1)^(1/(p(K-1))), clipped to
        [0.5, growth_max] after an acceptance and to [0.1, reject_shrink] after a
        rejection; K = 1 (the predictor was already converged) grows by growth_max.
        ``paper``: exponents 1/(p K_d) and 1/(p K) as printed, unclipped (dt_max bounds it),
        except that a rejection shrinks by at least 5 % (else a stalled err retries the same step).
        """
        g = self.scene.integrator
        p, kd = g.p, g.k_desired
        if not (math.isfinite(err_K) and math.isfinite(err_1)) or err_1 <= 0.0:
            return g.growth_max if converged else min(0.1, g.reject_shrink)
        if g.step_law == "paper":
            if err_K <= 0.0:
                return math.inf
            factor = (g.tol / err_1) ** (1.0 / (p * kd)) / (err_K / err_1) ** (1.0 / (p * K))
            # a rejection with factor ~ 1 (err stalled at TOL) would retry the identical step
            # forever: shrink by at least 5 % (the one guard added to the printed law)
            return factor if converged else min(factor, 0.95)
        if K == 1 or err_K <= 0.0:
            factor = g.growth_max
        else:
            factor = (g.tol / err_1) ** (1.0 / (p * (kd - 1))) / (err_K / err_1) ** (1.0 / (p * (K - 1)))
        if converged:
            return min(max(factor, 0.5), g.growth_max)
        return min(max(factor, 0.1), g.reject_shrink)

    # ------------------------------------------------------------------ kick-drift-kick
    def _attempt_kdk(self, dt: float):
        """Velocity Verlet or Boris (symmetric kick, rotate, drift, rotate, kick)."""
        st = self.state
        inv_m = st.inv_mass
        cstep = self._contacts(dt)
        V = st.V + cstep.J_imp * inv_m
        V_stream0 = V.copy()
        ki.kick(V, self.F, cstep.J_load, inv_m, 0.5 * dt, 0.5)
        if self.method == "boris" and self.magnetic:
            bx, by, bz = self.scene.field.B
            ki.boris_rotate(V, st.charge, inv_m, bx, by, bz, 0.5 * dt)
        R_new = np.empty_like(st.R)
        ki.drift(st.R, V, dt, R_new)
        if self.method == "boris" and self.magnetic:
            ki.boris_rotate(V, st.charge, inv_m, bx, by, bz, 0.5 * dt)
        self.forces.field_mask(R_new, self.mask_new)
        F_new = np.empty_like(self.F)
        self._evaluate(R_new, V, self.mask_new, F_new)
        ki.kick(V, F_new, cstep.J_load, inv_m, 0.5 * dt, 0.5)
        self._F_next = F_new
        return R_new, V, cstep, V_stream0

    # ------------------------------------------------------------------ bookkeeping
    def _accept(self, R_new, V_new, cstep: ContactStep, V_stream, dt: float, F_next=None) -> None:
        st = self.state
        if not (body.all_finite(R_new) and body.all_finite(V_new)):
            raise self._fail(f"the state became NaN or infinite at dt = {dt:.4g} s (the integrator "
                             f"'{self.method}' is unstable at this step)")
        speed = float(np.abs(V_new).max()) if V_new.size else 0.0
        if speed > 1e12:
            raise self._fail(f"a speed of {speed:.3g} m/s: the integrator '{self.method}' blew up "
                             f"at dt = {dt:.4g} s")
        self.work_contact += ki.kinetic_change(st.V, V_stream, st.mass)
        if cstep.count:
            self.work_contact += ki.impulse_work(cstep.J_load, st.R, R_new, dt)
            self.stats.contacts_total += cstep.count
            self.stats.contacts_max = max(self.stats.contacts_max, cstep.count)
            self.stats.impacts += cstep.impacts
            self.stats.passes_total += cstep.passes
            self.stats.passes_max = max(self.stats.passes_max, cstep.passes)
            self.stats.capped_solves += cstep.capped
            self.slide_stops.extend(cstep.stops)
        self.stats.solves += 1
        if self.contacts is not None:
            self.contacts.commit(cstep)
        st.R, st.V = R_new, V_new
        st.t += dt
        self.stats.accepted += 1
        self.stats.dt_history.append(dt)
        self.stats.rejections_in_row = 0
        if self.contacts is not None and cstep.ci is not None and cstep.ci.size:
            largest, _, _ = overlap_stats(cstep.ci, cstep.cj, st.R, st.radius)
            self.stats.max_overlap = max(self.stats.max_overlap, largest)
        if self.scene.wall is not None:
            w = self.scene.wall
            _, deepest, _ = body.wall_penalty_energy(st.R, st.radius, w.x, float(w.facing), 1.0, 1.0)
            self.stats.max_penetration = max(self.stats.max_penetration, deepest / float(st.radius.min())
                                             if st.count else 0.0)
            self._remove_outside()
        if F_next is not None and F_next.shape == st.R.shape:
            self.F = F_next
            self.mask, self.mask_new = self.mask_new, self.mask
        else:
            self._start_force()
        self._record()

    def _remove_outside(self) -> None:
        st = self.state
        half = 0.5 * self.scene.wall.window
        keep = (np.abs(st.R[1]) <= half) & (np.abs(st.R[2]) <= half)
        if keep.all():
            return
        before = self._energy_now()
        self.removed_ids.extend(int(i) for i in st.ids[~keep])
        st.keep(keep)
        self.forces.rebuild(st)
        self.mask = np.ones(st.count)
        self.mask_new = np.ones(st.count)
        self.F = np.zeros_like(st.R)
        if self.contacts is not None:
            self.contacts.memory = type(self.contacts.memory)()
        self.energy_removed += before - self._energy_now()

    def _energy_now(self) -> float:
        parts = self.forces.energies(self.state)
        return float(body.kinetic_energy(self.state.V, self.state.mass)) + sum(parts.values())

    def _ledger_row(self) -> None:
        st = self.state
        parts = self.forces.energies(st)
        kinetic = float(body.kinetic_energy(st.V, st.mass))
        total = kinetic + sum(parts.values())
        self.ledger_rows.append((st.t, kinetic, parts["near_field"], parts["spring"], parts["field"],
                                 parts["penalty"], total, self.work_contact, self.energy_removed))

    def _record(self) -> None:
        st = self.state
        n = self.stats.accepted
        if n % self.scene.output.ledger_every == 0:
            self._ledger_row()
        every = self.scene.output.snapshot_every
        if every and n % every == 0:
            self.snapshots.append((st.t, st.ids.copy(), st.R.T.copy(), st.V.T.copy()))
        if self.trace_ids:
            where = {int(i): k for k, i in enumerate(st.ids)}
            for pid in self.trace_ids:
                k = where.get(pid)
                if k is not None:
                    self.trace_rows[pid].append((st.t, *st.R[:, k], *st.V[:, k]))

    # ------------------------------------------------------------------ main loop
    def run(self) -> RunResult:
        scene = self.scene
        g = scene.integrator
        budget = scene.budget
        start = time.perf_counter()
        status, message = "done", ""
        self._start_force()
        self._ledger_row()
        if self.trace_ids:
            for pid in self.trace_ids:
                self.trace_rows[pid].append((0.0, *self.state.R[:, pid], *self.state.V[:, pid]))
        adaptive = self.method == "adaptive-phi"
        self.dt = g.dt0
        try:
            while self.state.t < scene.duration * (1.0 - 1e-12):
                if self.state.count == 0:
                    message = f"no particles left at t = {self.state.t:.6g} s (all left the window)"
                    break
                if budget.max_steps and self.stats.accepted >= budget.max_steps:
                    status, message = "timeout", f"step budget of {budget.max_steps} steps reached"
                    break
                if budget.wall_time and time.perf_counter() - start > budget.wall_time:
                    status, message = "timeout", f"wall-time budget of {budget.wall_time:g} s reached"
                    break
                remaining = scene.duration - self.state.t
                dt = min(self.dt, remaining) if adaptive else min(g.dt0, remaining)
                if remaining - dt < 1e-9 * dt:
                    dt = remaining
                self.stats.attempts += 1
                if self.method in ("adaptive-phi", "fixed-phi", "euler"):
                    R_new, V_new, V_stream, cstep, K, err_1, err_K, ok = self._attempt_phi(dt, adaptive)
                    if not adaptive:
                        self._accept(R_new, V_new, cstep, V_stream, dt)
                    elif ok:
                        factor = self._step_factor(K, err_1, err_K, True)
                        self._accept(R_new, V_new, cstep, V_stream, dt)
                        if dt >= self.dt * (1.0 - 1e-12):
                            self.dt = min(g.dt_max, factor * dt)
                    else:
                        self.stats.rejected += 1
                        self.stats.rejections_in_row += 1
                        factor = self._step_factor(K, err_1, err_K, False)
                        self.dt = factor * dt
                        if self.stats.rejections_in_row > g.max_rejections:
                            raise self._fail(f"{self.stats.rejections_in_row} step rejections in a row "
                                             f"(last err = {err_K:.3g}, dt = {dt:.3g} s)")
                        if self.dt < g.dt_min:
                            raise self._fail(f"the step size fell to {self.dt:.3g} s, below "
                                             f"integrator.dt_min = {g.dt_min:g} s "
                                             f"(fixed-point iteration err = {err_K:.3g})")
                else:
                    R_new, V_new, cstep, V_stream = self._attempt_kdk(dt)
                    self._accept(R_new, V_new, cstep, V_stream, dt, F_next=self._F_next)
                self.progress.update(self.state.t, self.stats.accepted, dt)
        except SimulationError as exc:
            status, message = "failed", str(exc)
        self.progress.close()
        if not self.ledger_rows or self.ledger_rows[-1][0] != self.state.t:
            self._ledger_row()
        return self._result(status, message, time.perf_counter() - start)

    # ------------------------------------------------------------------ results
    def _coarse_step_warnings(self) -> list[str]:
        g = self.scene.integrator
        out = []
        if self.slide_stops:
            short = [s for s in self.slide_stops if s[1] < g.resolution_steps]
            if short:
                worst = min(short, key=lambda s: s[1])
                dt_rec = worst[0] / g.resolution_steps
                out.append(f"coarse step: {len(short)} friction stop(s) resolved by fewer than "
                           f"{g.resolution_steps} steps (worst: a slide of {worst[0]:.3g} s in "
                           f"{worst[1]} steps, its distance may be off by up to about "
                           f"{100.0 / worst[1] ** 2:.2g} %); recommended dt_max <= {dt_rec:.3g} s")
        if self.magnetic:
            omega = float(np.max(np.abs(self.state.charge) * self.state.inv_mass)) * float(
                np.linalg.norm(self.scene.field.B)) if self.state.count else 0.0
            dt_used = g.dt_max if self.method == "adaptive-phi" else g.dt0
            if omega * dt_used > 2.0 * math.pi / g.resolution_steps:
                out.append(f"coarse step: gyration |omega| dt = {omega * dt_used:.3g} resolves a turn by "
                           f"{2 * math.pi / (omega * dt_used):.1f} steps; recommended dt <= "
                           f"{2 * math.pi / (omega * g.resolution_steps):.3g} s")
        return out

    def _result(self, status: str, message: str, wall: float) -> RunResult:
        from .analysis import analyse

        scene = self.scene
        st = self.state
        positions = st.R.T.copy()
        d_tar = scene.output.d_tar
        if d_tar is None:
            if scene.particles.generator == "rsa-sphere":
                d_tar = 2.0 * scene.particles.sphere_radius
            else:
                p0 = np.asarray(scene.particles.positions, float)
                d_tar = 2.0 * float(np.linalg.norm(p0 - p0.mean(axis=0), axis=1).max()) + float(
                    st.radius.max() if st.count else 0.0)
        removed = len(self.removed_ids)
        fom = figures_of_merit(positions, st.mass, d_tar, self.initial_count, removed)
        fom["d_tar"] = d_tar
        if scene.wall is not None and st.count:
            skin = scene.contact.skin if scene.contact is not None else 1e-3
            dep = deposited_mask(positions, st.radius, scene.wall.x, scene.wall.facing, max(skin, 1e-3))
        else:
            dep = np.zeros(st.count, bool)
        fom_dep = figures_of_merit(positions[dep], st.mass[dep], d_tar, self.initial_count, removed)
        fom_dep["d_tar"] = d_tar
        ledger = np.asarray(self.ledger_rows)
        e0 = ledger[0, 6]
        balance = ledger[:, 6] - ledger[:, 7] + ledger[:, 8] - e0
        scale = max(abs(ledger[0, 1]) + abs(ledger[0, 2]) + abs(ledger[0, 3]) + abs(ledger[0, 4])
                    + abs(ledger[0, 5]), 1e-300)
        ledger_out = {
            "columns": ["t", "kinetic", "near_field", "spring", "field", "penalty", "total",
                        "work_contact", "energy_removed"],
            "rows": ledger.tolist(),
            "initial_total": float(e0),
            "final_total": float(ledger[-1, 6]),
            "work_contact": float(self.work_contact),
            "dissipated": float(-self.work_contact),
            "energy_removed": float(self.energy_removed),
            "drift": float(balance[-1]),
            "drift_max": float(np.abs(balance).max()),
            "drift_relative": float(np.abs(balance).max() / scale),
            "scale": float(scale),
        }
        if self.contacts is not None:
            largest, mean, count = self.contacts.overlaps(st)
        else:
            largest, mean, count = 0.0, 0.0, 0
        if scene.wall is not None and st.count:
            w = scene.wall
            _, deepest, mean_pen = body.wall_penalty_energy(st.R, st.radius, w.x, float(w.facing), 1.0, 1.0)
            a = float(st.radius.min())
        else:
            deepest = mean_pen = 0.0
            a = 1.0
        overlap = {
            "final_max_pair_overlap": largest, "final_mean_pair_overlap": mean,
            "final_overlapping_pairs": count,
            "final_max_wall_penetration": deepest / a, "final_mean_wall_penetration": mean_pen / a,
            "run_max_pair_overlap": max(self.stats.max_overlap, largest),
            "run_max_wall_penetration": max(self.stats.max_penetration, deepest / a),
            "units": "fractions of the particle radius",
        }
        timing = {
            "near_field_kernel_s": self.forces.kernel_seconds,
            "contact_detection_s": self.contacts.detect_seconds if self.contacts else 0.0,
            "contact_solve_s": self.contacts.solve_seconds if self.contacts else 0.0,
        }
        timing["rest_s"] = max(wall - sum(timing.values()), 0.0)
        timing["outside_kernel_fraction"] = 1.0 - timing["near_field_kernel_s"] / max(wall, 1e-300)
        warnings = self.warnings + self._coarse_step_warnings()
        traces = {pid: np.asarray(rows) for pid, rows in self.trace_rows.items()}
        result = RunResult(
            scene=scene, status=status, message=message, t=st.t, positions=positions,
            velocities=st.V.T.copy(), radii=st.radius.copy(), masses=st.mass.copy(), ids=st.ids.copy(),
            removed_ids=np.asarray(self.removed_ids, np.int64), fom=fom, fom_deposited=fom_dep,
            steps=self.stats.summary(), ledger=ledger_out, overlap=overlap, timing=timing,
            warnings=warnings, analysis={}, wall_time_s=wall, snapshots=self.snapshots,
            traces=traces, dt_series=np.asarray(self.stats.dt_history), complete=status == "done")
        result.analysis = analyse(result)
        return result


def run(scene: Scene, progress: bool = False) -> RunResult:
    """Run a scene to its duration (or budget, or failure) and return the result."""
    return Simulation(scene, progress=progress).run()
