"""Running a sweep over MPI ranks: the only module that imports mpi4py.MPI (which starts MPI).

Rank 0 is both the writer and a worker: its main thread runs points like every other
rank, while a coordinator thread hands out point indices on request and writes the rows
other ranks send back (polling with short sleeps, so no core spins in a blocking receive).
Points go out one at a time, longest expected first, so ranks never idle while points
remain. Workers send a heartbeat while they compute; a rank silent for ``HEARTBEAT_LOST``
seconds is declared lost (its point is left for a resume) so the sweep does not hang.

On SIGTERM or SIGUSR1 (Slurm's time-limit warning) no further points are handed out;
in-flight points may finish within the grace period, then the file is flushed and the
process exits with ``EXIT_CHECKPOINT`` ("checkpointed, requeue me"); running the same
command again resumes from the file.

**Errors never hang the job.** The start runs in stages (parse the sweep file on every
rank, plan on rank 0: lock, open the file, plan; broadcast: every rank checks it read the
same definition; warm-up: compile the kernels on rank 0, then load them on the others).
Each stage catches any exception on any rank and ends with one collective exchange of
the outcomes, so every rank learns of a failure anywhere and all of them stop together:
rank 0 prints one line (``error: ...``), a file this run created and wrote nothing into
is removed, the lock is released, and every rank exits 2 (bad input, refused) or 1 (an
internal error). Once points go out, a worker that fails outside a point (a point's own
exception is recorded as a failed row) reports to rank 0, which stops handing out
points, lets in-flight points finish (within ``--grace``), writes what it has and exits 1
with one line; a failed write on rank 0 does the same. A rank that cannot reach rank 0,
or a coordinator that broke, aborts the whole job (``MPI_Abort``) after closing the file.

Testing aids (environment variables, used by the tests only):

* ``SWEEP_FAULT=<stage>[:<rank>][,...]`` raises an error at that stage (on that rank, or
  on every rank): ``parse``, ``plan``, ``broadcast``, ``warmup``, ``point`` (before each
  point a rank runs, outside the point's own error handling), ``write`` (rank 0, before
  writing a row), ``finish`` (rank 0, closing the file).
* ``SWEEP_KILL_POINT=<index or id>``: the process SIGKILLs itself when it starts that point.
* ``SWEEP_TRACEBACK=1`` also prints the traceback of an internal error.

Killed MPICH jobs leave their shared-memory segment (``/dev/shm/mpich_shm_*``, 2 MB);
each start removes those of this user that no process maps or holds open and that are
older than ``SHM_MIN_AGE`` (:func:`remove_stale_shm`).

Exit status: 0 every point done, 1 some points failed or timed out, or the sweep stopped
on an error, 2 refused (bad sweep file, mis-launch, locked or foreign results file),
3 checkpointed (stopped by a signal).
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
import time
import traceback
import warnings
from pathlib import Path

from solver.provenance import library_versions

from .grid import Sweep, SweepError, check_base_scene, load_sweep
from .point import code_version, run_point
from .store import LockFile, Store

EXIT_OK, EXIT_FAILED_POINTS, EXIT_REFUSED, EXIT_CHECKPOINT = 0, 1, 2, 3
TAG_READY, TAG_WORK, TAG_STOP, TAG_BEAT, TAG_FATAL = 11, 12, 13, 14, 15
HEARTBEAT_EVERY = 10.0
#: the coordinator's polling period: short enough for a prompt reply, long enough that
#: waking up (and taking the GIL from rank 0's own computation) costs next to nothing
POLL_INTERVAL = 0.002
BATCH_ABOVE_RANKS = 64
HEARTBEAT_LOST = 120.0
POISON_ATTEMPTS = 2
#: a worker that reported an error and hears nothing from rank 0 for this long aborts the job
FATAL_WAIT = 30.0
#: seconds between progress lines off a terminal while points finish (``--progress-every``)
PROGRESS_EVERY = 5.0
#: ... and while none finishes (a line that says the sweep is alive)
PROGRESS_IDLE_EVERY = 30.0
STAGES = ("parse", "plan", "broadcast", "warmup", "point", "write", "finish")
SHM_DIR = Path("/dev/shm")
SHM_PREFIX = "mpich_shm_"
#: a segment younger than this may belong to a job still starting (it maps it at MPI_Init)
SHM_MIN_AGE = 60.0


def _comm():
    try:
        from mpi4py import MPI
    except ImportError:  # no MPI library at all: run on one process
        return None
    return MPI.COMM_WORLD


def launch_problem(size: int, rank: int, env=os.environ) -> str | None:
    """Why this launch is wrong (more tasks than ranks: N independent copies), or None."""
    for name in ("SLURM_STEP_NUM_TASKS", "SLURM_NTASKS", "PMI_SIZE", "OMPI_COMM_WORLD_SIZE"):
        value = env.get(name)
        if value and value.isdigit() and int(value) > size:
            hint = (
                "start it with 'srun --mpi=pmi2' (or mpiexec inside the job)"
                if name.startswith("SLURM")
                else "the MPI that started it is not the one mpi4py uses"
            )
            return (
                f"mis-launched: {name}={value} tasks but this MPI communicator has {size} rank(s), so "
                f"{value} independent copies would run the same sweep; {hint}"
            )
    procid = env.get("SLURM_PROCID")
    if procid and procid.isdigit() and size == 1 and int(procid) > 0:
        return (
            f"mis-launched: SLURM_PROCID={procid} but MPI rank {rank} of {size}; start it with "
            f"'srun --mpi=pmi2'"
        )
    return None


# ---------------------------------------------------------------- errors and fault injection


class InjectedFault(RuntimeError):
    """The error ``SWEEP_FAULT`` raises (tests only)."""


def inject_fault(stage: str, rank: int) -> None:
    """Raise :class:`InjectedFault` where ``SWEEP_FAULT`` names this stage (and rank)."""
    spec = os.environ.get("SWEEP_FAULT", "")
    for item in filter(None, (x.strip() for x in spec.split(","))):
        name, _, where = item.partition(":")
        if name == stage and where in ("", str(rank)):
            raise InjectedFault(f"injected fault (SWEEP_FAULT={spec})")


def describe(exc: BaseException) -> str:
    """One line: the exception's type, message and where it was raised (file:line)."""
    if os.environ.get("SWEEP_TRACEBACK"):
        traceback.print_exception(exc)
    frames = traceback.extract_tb(exc.__traceback__) if exc.__traceback__ else []
    where = f" ({frames[-1].filename.rsplit('/', 1)[-1]}:{frames[-1].lineno})" if frames else ""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}{': ' + text if text else ''}{where}"


def _attempt(stage: str, rank: int, work):
    """(value, failure): run one start-up stage's local work; failure is (exit code, message)."""
    try:
        inject_fault(stage, rank)
        return work(), None
    except SweepError as exc:
        return None, (EXIT_REFUSED, " ".join(str(exc).split()))
    except Exception as exc:  # noqa: BLE001 - any error must reach every rank, not hang them
        return None, (EXIT_FAILED_POINTS, f"sweep stopped at stage '{stage}' on rank {rank}: {describe(exc)}")


def _agree(comm, failure, payload=None):
    """Every rank's outcome of a stage, exchanged once: (the first failure or None, payloads).

    The one collective call of a stage, made by every rank whatever happened in it, so a
    failure on any rank stops all of them at the same point."""
    if comm is None or comm.Get_size() == 1:
        return failure, [payload]
    pairs = comm.allgather((failure, payload))
    failures = [f for f, _ in pairs if f is not None]
    return (failures[0] if failures else None), [p for _, p in pairs]


# ---------------------------------------------------------------- stale MPICH segments


def remove_stale_shm(min_age: float = SHM_MIN_AGE) -> list[str]:
    """Remove this user's MPICH shared-memory segments that killed jobs left behind.

    A segment is stale when it belongs to this user, is older than ``min_age`` seconds
    (MPICH maps it at start-up, within a second of creating it) and no process maps it or
    holds it open (:func:`sweep.submit.stale_mpich_segments`, which the requeue batch
    script also runs before each ``srun``). Other users' segments are left alone.
    """
    from .submit import stale_mpich_segments

    removed = []
    try:
        stale = stale_mpich_segments(SHM_DIR, min_age=min_age)
    except OSError:
        return []
    for path in stale:
        try:
            path.unlink()
            removed.append(path.name)
        except OSError:
            pass
    return removed


# ---------------------------------------------------------------- progress


def _duration(seconds: float) -> str:
    seconds = max(seconds, 0.0)
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{int(seconds // 60)} min {int(seconds % 60):02d} s"
    return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"


class Progress:
    """Points done / total, failures, elapsed, ETA and points per minute on stderr.

    On a terminal a live bar (redrawn at most every 0.5 s); otherwise (under mpiexec,
    srun, in a log) one line at most every ``every`` seconds while points finish and
    every ``PROGRESS_IDLE_EVERY`` seconds while none does, plus the first and the last.
    """

    def __init__(self, total: int, already: int, enabled: bool, every: float = PROGRESS_EVERY, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.total = total
        self.done = already
        self.failed = 0
        self.start = time.time()
        self.session_done = 0
        self.tty = self.stream.isatty()
        self.enabled = enabled
        self.every = every
        self.idle_every = max(every, PROGRESS_IDLE_EVERY)
        self.last = 0.0
        self.changed = False
        self.shown = -1
        self.lock = threading.Lock()

    def update(self, failed: bool, force: bool = False) -> None:
        with self.lock:
            self.done += 1
            self.session_done += 1
            self.failed += int(failed)
            self.changed = True
        self.show(force)

    def line(self, now: float) -> str:
        elapsed = now - self.start
        left = self.total - self.done
        rate = 60.0 * self.session_done / elapsed if elapsed > 0 and self.session_done else 0.0
        eta = "0 s" if left <= 0 else (_duration(60.0 * left / rate) if rate > 0 else "-")
        return (
            f"{self.done}/{self.total} points, {self.failed} failed, elapsed {_duration(elapsed)}, "
            f"ETA {eta}, {rate:.3g} points/min"
        )

    def show(self, force: bool = False) -> None:
        if not self.enabled:
            return
        with self.lock:
            now = time.time()
            wait = 0.5 if self.tty else (self.every if self.changed else self.idle_every)
            if not force and now - self.last < wait:
                return
            self.last = now
            self.changed = False
            self.shown = self.done
            text = self.line(now)
            if self.tty:
                filled = int(24 * self.done / self.total) if self.total else 24
                self.stream.write(f"\rsweep [{'#' * filled:<24}] {text}  ")
            else:
                self.stream.write(f"sweep: {text}\n")
            self.stream.flush()

    def note(self, text: str) -> None:
        """A line of its own (a failed point, a stop request) without breaking the bar."""
        with self.lock:
            self.stream.write(("\n" if self.tty and self.enabled and self.last else "") + text + "\n")
            self.stream.flush()
            self.last = 0.0 if self.tty else self.last

    def close(self) -> None:
        if not self.enabled:
            return
        if self.shown != self.done:  # the last count not shown yet
            self.show(force=True)
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _say(show: bool, text: str) -> None:
    if show:
        sys.stderr.write(text + "\n")
        sys.stderr.flush()


# ---------------------------------------------------------------- the coordinator


class _Coordinator:
    """State shared by rank 0's threads: the queue, the store, the stop flag."""

    def __init__(
        self, sweep: Sweep, store: Store, order: list[int], attempts: dict, progress: Progress, grace: float
    ):
        self.sweep = sweep
        self.store = store
        self.queue = list(order)
        self.attempts = attempts
        self.lock = threading.Lock()
        self.progress = progress
        self.stopping = threading.Event()
        self.stop_time = 0.0
        self.grace = grace
        self.host = socket.gethostname()
        self.failed = 0
        self.finished = 0
        self.lost: list[int] = []
        self.running: dict[int, int] = {}  # rank -> point index in flight
        self.suspects = {i for i in order if attempts.get(sweep.points[i].id, 0) > 0}
        #: the first error that stopped the sweep (one line), or None
        self.fatal: str | None = None
        self.server_broken = False

    WAIT = -1

    def next_point(self, rank: int, host: str, pid: int) -> int | None:
        """The next point for a rank, ``None`` when there is none, or ``WAIT``.

        Suspects (points that were in flight when an earlier run died) go first but one at
        a time, so that if one kills the job again it is the only suspect in flight, and
        the poison rule does not blame its innocent neighbours.
        """
        with self.lock:
            if self.stopping.is_set() or not self.queue:
                return None
            suspect_running = any(i in self.suspects for i in self.running.values())
            pick = None
            for k, index in enumerate(self.queue):
                if index not in self.suspects or not suspect_running:
                    pick = k
                    break
            if pick is None:
                return self.WAIT
            index = self.queue[pick]
            point = self.sweep.points[index]
            self.store.record_attempt(point, rank, host, pid)  # before it runs: the poison rule
            self.queue.pop(pick)
            self.attempts[point.id] = self.attempts.get(point.id, 0) + 1
            self.running[rank] = index
            return index

    def finish(self, index: int, row: dict, positions, rank: int, host: str) -> None:
        point = self.sweep.points[index]
        with self.lock:
            self.running.pop(rank, None)
            inject_fault("write", 0)
            self.store.write_row(point, row, positions, rank, host, self.attempts.get(point.id, 1))
            bad = row["status"] != "done"
            self.failed += int(bad)
            self.finished += 1
        self.progress.update(bad)
        if bad and row["status"] == "failed":
            self.progress.note(f"sweep: point {point.index} ({point.id}) failed: {row['message']}")

    def request_stop(self, why: str) -> None:
        if not self.stopping.is_set():
            self.stop_time = time.time()
            self.stopping.set()
            self.progress.note(
                f"sweep: {why}: no more points are handed out; in-flight points may finish "
                f"within {self.grace:g} s"
            )

    def fail(self, message: str, abandoned: int | None = None) -> None:
        """An error stops the sweep: no more points are handed out, in-flight ones may finish
        within the grace period; the first message is the one line reported at the end."""
        with self.lock:
            if self.fatal is None:
                self.fatal = message
            if abandoned is not None:
                for r in [r for r, i in self.running.items() if i == abandoned]:
                    del self.running[r]  # (the grace watch must not abandon it twice)
            if abandoned is not None and self.store is not None:
                try:  # it did not kill anything: not a suspect on resume
                    self.store.record_abandoned(self.sweep.points[abandoned])
                except Exception:  # noqa: BLE001 - the store may be what failed
                    pass
            if not self.stopping.is_set():
                self.stop_time = time.time()
                self.stopping.set()


def _plan(sweep: Sweep, store: Store, retry_failed: bool, only: int | None) -> tuple[list[int], dict, int]:
    """Indices to run (longest expected first), attempt counts, and points already done."""
    status = store.latest_status()
    attempts = store.attempts()
    walls = store.wall_times()
    todo, already = [], 0
    host = socket.gethostname()
    for p in sweep.points:
        st = status.get(p.id)
        if st == "done" or (st in ("failed", "timeout") and not retry_failed):
            already += 1
            continue
        if st is None and attempts.get(p.id, 0) >= POISON_ATTEMPTS:
            # it was started twice and never finished: it kills its process; do not run it again
            row = {
                "point_id": p.id,
                "status": "failed",
                "version": code_version(),
                "message": f"killed its process {attempts[p.id]} times (started, never finished); "
                f"rerun with --retry-failed after fixing the cause",
            }
            store.write_row(p, row, None, -1, host, attempts[p.id])
            already += 1
            continue
        todo.append(p.index)
    cost = {i: walls.get(sweep.points[i].id, sweep.cost_estimate(sweep.points[i])) for i in todo}
    suspect = {i: attempts.get(sweep.points[i].id, 0) > 0 for i in todo}
    todo.sort(key=lambda i: (not suspect[i], -cost[i], i))
    if only is not None:
        todo = todo[:only]
    return todo, attempts, already


def _warm_up(sweep: Sweep) -> None:
    """Compile (rank 0) or load (others) the kernels of the base scene's terms."""
    import solver
    from solver.health import SolverWarning
    from solver.scene import apply_overrides, scene_from_dict

    base = apply_overrides(sweep.base_dict, {"duration": 1e-4, "budget.max_steps": 2})
    scene = scene_from_dict(base)
    if scene.particles.generator == "rsa-sphere":
        scene = scene.replace(**{"particles.count": min(scene.particles.count, 20)})
    scenes = [scene]
    if scene.contact is not None and scene.wall is not None:
        # the droplet starts apart, so its two steps touch no contact kernel: two spheres
        # touching each other and the wall, pressed on it, do (soft sub-steps included)
        a = scene.particles.radius
        x = scene.wall.x + scene.wall.facing * a * 1.0005
        touching = {
            "particles": {
                "generator": "list",
                "radius": a,
                "density": scene.particles.density,
                "charge": scene.particles.charge,
                "positions": [[x, 0.0, 0.0], [x + scene.wall.facing * 2.001 * a, 0.0, 0.0]],
                "velocities": [[-scene.wall.facing * 1.0, 0.5, 0.0], [-scene.wall.facing * 2.0, 0.0, 0.0]],
            },
            "duration": 2e-3,
            "budget": {"max_steps": 3},
            "output": {"d_tar": 1.0},
        }
        scenes.append(scene_from_dict({**scene.to_dict(), **touching}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SolverWarning)
        for warm in scenes:
            solver.run(warm)


def _inject_fault(point) -> None:
    """Testing aid: ``SWEEP_KILL_POINT=<index or id>`` makes the process SIGKILL itself when
    it starts that point (to test the poison-point rule and resume after kill -9)."""
    target = os.environ.get("SWEEP_KILL_POINT")
    if target and target in (str(point.index), point.id):
        os.kill(os.getpid(), signal.SIGKILL)


def _run(sweep: Sweep, index: int, rank: int = 0):
    point = sweep.points[index]
    inject_fault("point", rank)
    _inject_fault(point)
    return run_point(point, sweep.base_dict)


# ---------------------------------------------------------------- the start-up stages


def run_sweep(
    sweep_path: str,
    out: str,
    force: bool = False,
    retry_failed: bool = False,
    threads: int = 1,
    progress: bool = True,
    grace: float = 60.0,
    only: int | None = None,
    flush_interval: float | None = None,
    progress_every: float = PROGRESS_EVERY,
) -> int:
    comm = _comm()
    # A stop request can come while the sweep still loads, plans or compiles (a minute on a
    # cold cache): remember it from now on (after MPI's own handlers are installed), and let
    # the lead act on it as soon as it starts handing out points.
    early_stop: list[str] = []
    previous = {
        sig: signal.signal(sig, lambda signum, frame: early_stop.append(signal.Signals(signum).name))
        for sig in (signal.SIGTERM, signal.SIGUSR1)
    }
    try:
        return _start(
            comm,
            sweep_path,
            out,
            force,
            retry_failed,
            threads,
            progress,
            grace,
            only,
            flush_interval,
            progress_every,
            early_stop,
        )
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _start(
    comm,
    sweep_path,
    out,
    force,
    retry_failed,
    threads,
    progress,
    grace,
    only,
    flush_interval,
    progress_every,
    early_stop,
) -> int:
    size = comm.Get_size() if comm is not None else 1
    rank = comm.Get_rank() if comm is not None else 0
    show = progress and rank == 0

    def refuse(failure) -> int:
        code, message = failure
        if rank == 0:
            sys.stderr.write(f"error: {message}\n")
            sys.stderr.flush()
        return code

    # parse: every rank reads and checks the sweep file itself
    def parse() -> Sweep:
        problem = launch_problem(size, rank)
        if problem:
            raise SweepError(problem)
        loaded = load_sweep(sweep_path)
        from solver.kernels.jit import set_threads

        set_threads(threads)
        return loaded

    sweep, failure = _attempt("parse", rank, parse)
    failure, names = _agree(comm, failure, socket.gethostname())
    if failure:
        return refuse(failure)
    first_on_host = names.index(names[rank])  # cleans this host's stale segments

    # plan: rank 0 takes the lock, opens (or creates) the file and plans the points
    lock = LockFile(out)
    opened: list[Store] = []

    def plan():
        remove_stale = remove_stale_shm() if rank == first_on_host else []
        if rank != 0:
            return None
        if Path(out).is_dir():
            raise SweepError(f"--out '{out}' is a directory; give the results file's name")
        if not Path(out).resolve().parent.is_dir():
            raise SweepError(f"--out '{out}': its folder does not exist")
        check_base_scene(sweep)
        lock.acquire()
        store = Store(out, sweep, force=force)
        opened.append(store)
        if remove_stale:
            _say(
                show,
                f"sweep: removed {len(remove_stale)} stale MPICH shared-memory segment(s) of killed "
                f"jobs from {SHM_DIR}",
            )
        if store.rebuilt:
            _say(show, f"sweep: {out} was left half-created by an earlier run (no results in it); rebuilt it")
        # batch the writes only where one writer could not keep up with every rank; after
        # an unclean end write each attempt at once, so the poison rule sees every start
        auto = 0.0 if size <= BATCH_ABOVE_RANKS else 1.0
        interval = auto if flush_interval is None else flush_interval
        store.flush_interval = 0.0 if store.last_run_unclean() else interval
        return _plan(sweep, store, retry_failed, only)

    def give_up(failure) -> int:
        if rank == 0:
            for store in opened:
                store.discard_if_new()
            lock.release()
        return refuse(failure)

    planned, failure = _attempt("plan", rank, plan)
    failure, _ = _agree(comm, failure)
    if failure:
        return give_up(failure)

    # broadcast: every rank must have read the same definition as rank 0
    fingerprint, failure = _attempt("broadcast", rank, lambda: sweep.fingerprint)
    failure, prints = _agree(comm, failure, fingerprint)
    if failure is None and any(fp != prints[0] for fp in prints):
        odd = [k for k, fp in enumerate(prints) if fp != prints[0]]
        failure = (
            EXIT_REFUSED,
            f"rank(s) {odd} read another sweep definition from '{sweep_path}' than "
            f"rank 0 (the file changed while the sweep started, or the nodes see "
            f"different files); start it again",
        )
    if failure:
        return give_up(failure)

    # warm-up: compile once on rank 0, then the others load the cached kernels
    started = time.time()
    _say(
        show,
        "sweep: compiling the kernels on rank 0 (about a minute the first time; later runs load "
        "them from the cache) ...",
    )
    _, failure = _attempt("warmup", rank, lambda: _warm_up(sweep) if rank == 0 else None)
    failure, _ = _agree(comm, failure)
    if failure:
        return give_up(failure)
    _say(show, f"sweep: kernels ready on rank 0 in {time.time() - started:.1f} s")
    hosts = [socket.gethostname()]
    if size > 1:
        started = time.time()
        _, failure = _attempt("warmup", rank, lambda: _warm_up(sweep) if rank != 0 else None)
        failure, hosts = _agree(comm, failure, socket.gethostname())
        if failure:
            return give_up(failure)
        _say(show, f"sweep: kernels loaded on the other {size - 1} rank(s) in {time.time() - started:.1f} s")

    if rank != 0:
        return _worker(comm, sweep, rank)
    order, attempts, already = planned
    try:
        return _lead(
            comm,
            sweep,
            opened[0],
            lock,
            order,
            attempts,
            already,
            size,
            progress,
            grace,
            hosts,
            early_stop,
            progress_every,
        )
    except Exception as exc:  # noqa: BLE001 - a last net: the workers must not wait for rank 0
        opened[0].close()
        lock.release()
        sys.stderr.write(f"error: sweep stopped on rank 0: {describe(exc)}; results so far in {out}\n")
        sys.stderr.flush()
        if comm is not None and size > 1:
            comm.Abort(EXIT_FAILED_POINTS)
        return EXIT_FAILED_POINTS


# ---------------------------------------------------------------- workers


def _worker(comm, sweep: Sweep, rank: int) -> int:
    from mpi4py import MPI

    host, pid = socket.gethostname(), os.getpid()
    signal.signal(signal.SIGTERM, lambda *a: None)  # the lead decides; finish the point in hand
    signal.signal(signal.SIGUSR1, lambda *a: None)
    try:
        comm.send((None, None, None, host, pid), dest=0, tag=TAG_READY)
        while True:
            req = comm.irecv(source=0, tag=MPI.ANY_TAG)
            status = MPI.Status()
            while True:
                done, msg = req.test(status=status)
                if done:
                    break
                time.sleep(POLL_INTERVAL)
            if status.Get_tag() == TAG_STOP:
                break
            index = msg
            beating = threading.Event()
            beat = threading.Thread(target=_heartbeat, args=(comm, beating), daemon=True)
            beat.start()
            try:
                row, positions = _run(sweep, index, rank)
            finally:
                beating.set()
                beat.join()
            comm.send((index, row, positions, host, pid), dest=0, tag=TAG_READY)
    except Exception as exc:  # noqa: BLE001 - report it to rank 0, which stops the sweep
        return _worker_failed(comm, f"sweep stopped at stage 'point' on rank {rank}: {describe(exc)}")
    return EXIT_OK


def _worker_failed(comm, message: str) -> int:
    """Tell rank 0, wait for its stop; abort the job if it does not come."""
    from mpi4py import MPI

    try:
        comm.send(message, dest=0, tag=TAG_FATAL)
        deadline = time.time() + FATAL_WAIT
        status = MPI.Status()
        while time.time() < deadline:
            if comm.Iprobe(source=0, tag=MPI.ANY_TAG, status=status):
                tag = status.Get_tag()
                comm.recv(source=0, tag=tag)
                if tag == TAG_STOP:
                    return EXIT_FAILED_POINTS
                continue  # a point sent before rank 0 read the report: not run
            time.sleep(POLL_INTERVAL)
    except Exception:  # noqa: BLE001 - rank 0 is unreachable: abort below
        pass
    sys.stderr.write(f"error: {message} (rank 0 did not answer; the job is aborted)\n")
    sys.stderr.flush()
    comm.Abort(EXIT_FAILED_POINTS)
    return EXIT_FAILED_POINTS  # pragma: no cover


def _heartbeat(comm, stop: threading.Event) -> None:
    while not stop.wait(HEARTBEAT_EVERY):
        comm.send(None, dest=0, tag=TAG_BEAT)


def _serve(comm, coord: _Coordinator, workers: int) -> None:
    """Rank 0's coordinator thread; if it breaks itself, the lead aborts the job."""
    try:
        _serve_loop(comm, coord, workers)
    except Exception as exc:  # noqa: BLE001
        coord.server_broken = True
        coord.fail(f"sweep stopped on rank 0 (the coordinator broke): {describe(exc)}")


def _serve_loop(comm, coord: _Coordinator, workers: int) -> None:
    """Answer requests, write rows, watch for lost ranks."""
    from mpi4py import MPI

    status = MPI.Status()
    active = workers
    in_flight: dict[int, int] = {}
    heard: dict[int, float] = {}
    waiting: dict[int, tuple] = {}

    def hand_out(source: int, host: str, pid: int):
        try:
            return coord.next_point(source, host, pid)
        except Exception as exc:  # noqa: BLE001 - recording the attempt failed: stop
            coord.fail(f"sweep stopped at stage 'write' on rank 0: {describe(exc)}")
            return None

    while active > 0:
        if comm.Iprobe(source=MPI.ANY_SOURCE, tag=MPI.ANY_TAG, status=status):
            source, tag = status.Get_source(), status.Get_tag()
            msg = comm.recv(source=source, tag=tag)
            heard[source] = time.time()
            if tag == TAG_BEAT:
                continue
            if tag == TAG_FATAL:
                waiting.pop(source, None)
                coord.fail(msg, abandoned=in_flight.pop(source, None))
                with coord.lock:
                    coord.running.pop(source, None)
                comm.send(None, dest=source, tag=TAG_STOP)
                active -= 1
                continue
            index, row, positions, host, pid = msg
            if index is not None:
                in_flight.pop(source, None)
                try:
                    coord.finish(index, row, positions, source, host)
                except Exception as exc:  # noqa: BLE001 - the row is lost (computed again on resume)
                    coord.fail(f"sweep stopped at stage 'write' on rank 0: {describe(exc)}", abandoned=index)
            nxt = hand_out(source, host, pid)
            if nxt is None:
                comm.send(None, dest=source, tag=TAG_STOP)
                active -= 1
            elif nxt == coord.WAIT:
                waiting[source] = (host, pid)
            else:
                in_flight[source] = nxt
                comm.send(nxt, dest=source, tag=TAG_WORK)
            continue
        time.sleep(POLL_INTERVAL)
        coord.progress.show()
        if coord.store is not None and coord.store.flush_interval > 0:
            with coord.lock:
                if coord.store is not None:
                    coord.store.maybe_flush()
        for source, (host, pid) in list(waiting.items()):
            nxt = hand_out(source, host, pid)
            if nxt == coord.WAIT:
                continue
            del waiting[source]
            if nxt is None:
                comm.send(None, dest=source, tag=TAG_STOP)
                active -= 1
            else:
                in_flight[source] = nxt
                heard[source] = time.time()
                comm.send(nxt, dest=source, tag=TAG_WORK)
        now = time.time()
        for source in list(in_flight):
            if now - heard.get(source, now) > HEARTBEAT_LOST:
                lost = in_flight.pop(source)
                coord.lost.append(source)
                with coord.lock:
                    coord.running.pop(source, None)
                coord.progress.note(
                    f"sweep: rank {source} silent for {HEARTBEAT_LOST:g} s, declared lost; "
                    f"its point {lost} is left for a resume"
                )
                active -= 1


# ---------------------------------------------------------------- rank 0


def _lead(
    comm,
    sweep,
    store: Store,
    lock: LockFile,
    order,
    attempts,
    already,
    size,
    show,
    grace,
    hosts,
    early_stop=(),
    progress_every: float = PROGRESS_EVERY,
) -> int:
    progress = Progress(len(sweep.points), already, show, every=progress_every)
    coord = _Coordinator(sweep, store, order, attempts, progress, grace)
    try:
        store.begin_run(
            {
                "mpi_size": size,
                "hosts": sorted(set(hosts)),
                "ranks_per_host": _count(hosts),
                "job_id": os.environ.get("SLURM_JOB_ID", ""),
                "command": " ".join(sys.argv),
                "code_version": code_version(),
                **library_versions(),
                "planned": len(order),
                "already_done": already,
            }
        )
    except Exception as exc:  # noqa: BLE001 - nothing handed out yet: stop every rank now
        coord.fail(f"sweep stopped at stage 'write' on rank 0: {describe(exc)}")

    def on_signal(signum, frame):
        coord.request_stop(f"received {signal.Signals(signum).name}")

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGUSR1, signal.SIGINT)}
    if early_stop:
        coord.request_stop(f"received {early_stop[0]} while starting")
    server = None
    if comm is not None and size > 1:
        server = threading.Thread(target=_serve, args=(comm, coord, size - 1), daemon=True)
        server.start()
    watchdog = threading.Thread(target=_grace_watch, args=(coord, store, lock), daemon=True)
    watchdog.start()
    ticker = threading.Event()
    if server is None:  # the coordinator thread shows the idle lines; without one, a ticker does
        threading.Thread(target=_tick, args=(progress, ticker), daemon=True).start()
    host, pid = socket.gethostname(), os.getpid()
    progress.show(force=True)
    stage, index = "write", None
    try:
        while True:
            stage, index = "write", None
            index = coord.next_point(0, host, pid)
            if index is None:
                break
            if index == coord.WAIT:
                time.sleep(0.05)
                continue
            stage = "point"
            row, positions = _run(sweep, index, 0)
            stage = "write"
            coord.finish(index, row, positions, 0, host)
    except Exception as exc:  # noqa: BLE001 - stop handing out; the others finish in-flight points
        # the point in hand did not kill anything: it is no suspect on resume
        coord.fail(
            f"sweep stopped at stage '{stage}' on rank 0: {describe(exc)}",
            abandoned=index if isinstance(index, int) and index >= 0 else None,
        )
    if server is not None:
        while server.is_alive():
            server.join(timeout=0.5)
    ticker.set()
    for s, h in old.items():
        signal.signal(s, h)
    remaining = len(coord.queue)
    try:
        inject_fault("finish", 0)
        progress.close()
        checkpointed = coord.stopping.is_set() and (remaining > 0 or coord.lost) and coord.fatal is None
        outcome = (
            "failed"
            if coord.fatal
            else "checkpointed"
            if checkpointed
            else ("completed" if not coord.lost else "ranks lost")
        )
        with coord.lock:
            latest = store.latest_status()
            not_done = sum(latest.get(p.id) != "done" for p in sweep.points)
            store.end_run(
                outcome,
                {
                    "finished": coord.finished,
                    "failed": coord.failed,
                    "left": remaining,
                    "lost_ranks": coord.lost,
                    "not_done_in_file": not_done,
                    **({"error": coord.fatal} if coord.fatal else {}),
                },
            )
            store.close()
            coord.store = None
    except Exception as exc:  # noqa: BLE001
        with coord.lock:
            store.close()
            coord.store = None
        lock.release()
        message = f"sweep stopped at stage 'finish' on rank 0: {describe(exc)}"
        sys.stderr.write(
            f"error: {message}; results so far in {store.path} (run the same command to resume)\n"
        )
        sys.stderr.flush()
        return _end(comm, coord, EXIT_FAILED_POINTS)
    lock.release()
    if coord.fatal:
        sys.stderr.write(
            f"error: {coord.fatal}; {coord.finished} point(s) of this run are in {store.path} "
            f"({remaining} left; run the same command to resume)\n"
        )
        sys.stderr.flush()
        return _end(comm, coord, EXIT_FAILED_POINTS)
    sys.stderr.write(
        f"sweep: {outcome}: {coord.finished} points this run ({coord.failed} not done), "
        f"{remaining} left; results in {store.path}\n"
    )
    if checkpointed:
        return _end(comm, coord, EXIT_CHECKPOINT)
    return _end(comm, coord, EXIT_FAILED_POINTS if not_done else EXIT_OK)


def _end(comm, coord: _Coordinator, code: int) -> int:
    """The lead's exit: a rank that may still wait for rank 0 (lost, or its coordinator
    broke) would hang MPI_Finalize, so those cases abort the job (the file is closed)."""
    if comm is not None and comm.Get_size() > 1 and (coord.lost or coord.server_broken):
        sys.stderr.flush()
        comm.Abort(EXIT_CHECKPOINT if coord.lost and not coord.fatal else EXIT_FAILED_POINTS)
    return code


def _tick(progress: Progress, stop: threading.Event) -> None:
    while not stop.wait(1.0):
        progress.show()


def _grace_watch(coord: _Coordinator, store: Store, lock: LockFile) -> None:
    """After a stop request, leave at the end of the grace period even if rank 0's own
    point is still running: flush, close, release the lock, exit 'checkpointed' (or 1
    after an error)."""
    coord.stopping.wait()
    deadline = coord.stop_time + coord.grace
    while time.time() < deadline:
        time.sleep(0.2)
        if coord.store is None:
            return
    with coord.lock:
        if coord.store is None:
            return
        try:
            for index in coord.running.values():
                store.record_abandoned(coord.sweep.points[index])
            store.end_run(
                "failed" if coord.fatal else "checkpointed",
                {
                    "finished": coord.finished,
                    "abandoned": sorted(coord.running.values()),
                    **({"error": coord.fatal} if coord.fatal else {}),
                },
            )
        except Exception:  # noqa: BLE001 - the store may be what failed; leave anyway
            pass
        store.close()
        coord.store = None
    lock.release()
    if coord.fatal:
        sys.stderr.write(
            f"error: {coord.fatal}; grace period over, in-flight points abandoned; results so "
            f"far in {store.path}\n"
        )
    else:
        sys.stderr.write("sweep: checkpointed (grace period over, in-flight points abandoned)\n")
    sys.stderr.flush()
    os._exit(EXIT_FAILED_POINTS if coord.fatal else EXIT_CHECKPOINT)


def _count(hosts: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for h in hosts:
        out[h] = out.get(h, 0) + 1
    return out
