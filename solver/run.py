"""The step loop: one fixed, readable order per step [docs/model.md §3, 4, 5].

Every step, from the accepted state (t, R, V) with its smooth force F^L:

1. contacts from the start state (collide, then stream): the contact model's impulses;
2. the integrator's attempt (phi-rule with fixed-point iteration, or kick-drift-kick);
3. accept or reject (the step control; only the adaptive phi-rule rejects);
4. on acceptance: book the contacts' work, commit the contact memory, move the state,
   remove particles that left the window, evaluate F at the new state (or reuse the
   integrator's), and let the observers record.

A run stops with status ``done`` at the scene's duration, ``timeout`` past its budget,
or ``failed`` (NaN, a runaway speed, dt below its floor, too many rejections in a row,
a fixed-step iteration that does not converge) with a message saying when and why;
whatever was computed is kept in the :class:`~solver.result.RunResult`.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import result as res
from .analysis import analyse
from .contacts import ContactImpulses, make_contact_model
from .integrators import Attempt, SimulationError, make_integrator
from .kernels import body
from .observers import EnergyLedger, FrictionStops, Recorder, StepStatistics
from .progress import Progress
from .result import RunResult
from .scene import Scene
from .state import initial_state

__all__ = ["RunResult", "SimulationError", "run"]


def _check_finite(attempt: Attempt, where: str, method: str) -> None:
    if not (body.all_finite(attempt.R) and body.all_finite(attempt.V)):
        raise SimulationError(
            f"{where}: the state became NaN or infinite at dt = {attempt.dt:.4g} s (the "
            f"integrator '{method}' is unstable at this step)"
        )
    speed = float(np.abs(attempt.V).max()) if attempt.V.size else 0.0
    if speed > 1e12:
        raise SimulationError(
            f"{where}: a speed of {speed:.3g} m/s: the integrator '{method}' blew up at "
            f"dt = {attempt.dt:.4g} s"
        )


def run(scene: Scene, progress: bool = False) -> RunResult:
    """Run a scene to its duration (or budget, or failure) and return the result."""
    start = time.perf_counter()
    state = initial_state(scene)
    initial_count = state.count
    integrator, forces, control = make_integrator(scene, state)
    contacts = make_contact_model(scene, state)
    if hasattr(integrator, "contacts"):
        integrator.contacts = contacts  # respa steps the soft contacts in its sub-steps
    step_limit = getattr(integrator, "step_limit", None)
    if hasattr(contacts, "long_steps"):  # the step limits judge stops by the method's order
        contacts.order = integrator.order
        contacts.long_steps = math.ceil(scene.integrator.resolution_steps ** (2.0 / integrator.order) - 1e-9)
    stats, stops, recorder = StepStatistics(), FrictionStops(), Recorder(scene)
    ledger = EnergyLedger(forces, scene.output.ledger_every, getattr(contacts, "stored_energy", None))
    bar = Progress(scene.duration, progress)
    removed_ids: list[int] = []

    def smooth_force():
        mask = np.ones(state.count)
        forces.field_mask(state.R, mask)
        F = np.zeros_like(state.R)
        forces.evaluate(state.R, state.V, mask, F)
        return F

    F = smooth_force()
    ledger.record(state)
    recorder.start(state)
    status, message = "done", ""
    try:
        while state.t < scene.duration * (1.0 - 1e-12):
            if state.count == 0:
                message = f"no particles left at t = {state.t:.6g} s (all left the window)"
                break
            if scene.budget.max_steps and stats.accepted >= scene.budget.max_steps:
                status, message = "timeout", f"step budget of {scene.budget.max_steps} steps reached"
                break
            if scene.budget.wall_time and time.perf_counter() - start > scene.budget.wall_time:
                status, message = "timeout", f"wall-time budget of {scene.budget.wall_time:g} s reached"
                break
            where = f"t = {state.t:.6g} s, step {stats.accepted + 1}"
            dt = control.next_dt(scene.duration - state.t, step_limit(state) if step_limit else math.inf)
            stats.attempts += 1
            # 1. contacts from the start state
            if contacts is None:
                impulses = ContactImpulses.none(state.count)
            else:
                impulses = contacts.resolve(state, F * state.inv_mass, dt, state.t, integrator.contact_phi)
            # 2. the attempt, 3. accept or reject
            attempt = integrator.attempt(state, F, impulses, dt, where)
            limit = control.physical_limit(impulses.closing_rate, impulses.slide_dt)
            if not control.verdict(
                dt, attempt.K, attempt.err_1, attempt.err, attempt.converged, where, limit
            ):
                continue
            _check_finite(attempt, where, scene.integrator.method)
            # 4. commit
            ledger.book_contacts(state, attempt.R, attempt.V_jump, impulses, dt, attempt.contact_work)
            stats.contacts(impulses)
            stops.step(impulses)
            if contacts is not None:
                contacts.commit(impulses)
            state.R, state.V = attempt.R, attempt.V
            state.t += dt
            stats.step(dt, state, impulses, scene.wall)
            if scene.wall is not None and _remove_outside(scene, state, removed_ids, ledger):
                forces.rebuild(state)
                if contacts is not None:
                    contacts.reset(state)
            fresh = attempt.F_end is not None and attempt.F_end.shape == state.R.shape
            F = attempt.F_end if fresh else smooth_force()
            ledger.step(state, stats.accepted)
            recorder.step(state, stats.accepted)
            bar.update(state.t, stats.accepted, dt)
    except SimulationError as exc:
        status, message = "failed", str(exc)
    bar.close()
    return _result(
        scene,
        state,
        initial_count,
        removed_ids,
        status,
        message,
        time.perf_counter() - start,
        stats=stats,
        ledger=ledger,
        recorder=recorder,
        stops=stops,
        contacts=contacts,
        forces=forces,
        integrator=integrator,
        control=control,
    )


def _remove_outside(scene: Scene, state, removed_ids: list[int], ledger: EnergyLedger) -> bool:
    """Remove the particles farther than window/2 from the target axis [docs/model.md §6];
    their energy is booked as removed. True if any left."""
    half = 0.5 * scene.wall.window
    keep = (np.abs(state.R[1]) <= half) & (np.abs(state.R[2]) <= half)
    if keep.all():
        return False
    before = ledger.energy(state)
    removed_ids.extend(int(i) for i in state.ids[~keep])
    state.keep(keep)
    ledger.book_removal(before, ledger.energy(state))
    return True


def _result(
    scene,
    state,
    initial_count,
    removed_ids,
    status,
    message,
    wall,
    *,
    stats,
    ledger,
    recorder,
    stops,
    contacts,
    forces,
    integrator,
    control,
) -> RunResult:
    fom, fom_dep = res.populations(scene, state, initial_count, len(removed_ids))
    steps = stats.summary(integrator.iterations, forces.evaluations, control.rejected)
    steps["limit_retries"] = control.limited
    steps["limited_steps"] = control.limited_steps
    result = RunResult(
        scene=scene,
        status=status,
        message=message,
        t=state.t,
        positions=state.R.T.copy(),
        velocities=state.V.T.copy(),
        radii=state.radius.copy(),
        masses=state.mass.copy(),
        ids=state.ids.copy(),
        removed_ids=np.asarray(removed_ids, np.int64),
        fom=fom,
        fom_deposited=fom_dep,
        steps=steps,
        ledger=ledger.finish(state),
        overlap=res.overlap_report(scene, state, contacts, stats.max_overlap, stats.max_penetration),
        timing=res.timing_report(wall, forces.kernel_seconds, contacts),
        warnings=res.coarse_step_warnings(scene, state, stops.stops, integrator.order, integrator.adaptive),
        analysis={},
        wall_time_s=wall,
        snapshots=recorder.snapshots,
        traces=recorder.traces(),
        dt_series=np.asarray(stats.dt_history),
        complete=status == "done",
        contact_model=contacts.describe() if contacts is not None else {"model": "none"},
        near_field=forces.describe(state),
    )
    from .health import diverged, emit_warnings  # blow-up detection [solver/health.py]

    reason = diverged(result) if result.status == "done" else None
    if reason:
        result.status, result.message, result.complete = "failed", reason, False
    emit_warnings(result)
    result.analysis = analyse(result)
    return result
