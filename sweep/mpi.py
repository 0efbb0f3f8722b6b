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

Exit status: 0 every point done, 1 some points failed or timed out, 2 refused (bad sweep
file, mis-launch, locked or foreign results file), 3 checkpointed (stopped by a signal).
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

from solver.provenance import library_versions

from .grid import Sweep, SweepError, check_base_scene, load_sweep
from .point import code_version, run_point
from .store import LockFile, Store

EXIT_OK, EXIT_FAILED_POINTS, EXIT_REFUSED, EXIT_CHECKPOINT = 0, 1, 2, 3
TAG_READY, TAG_WORK, TAG_STOP, TAG_BEAT = 11, 12, 13, 14
HEARTBEAT_EVERY = 10.0
#: the coordinator's polling period: short enough for a prompt reply, long enough that
#: waking up (and taking the GIL from rank 0's own computation) costs next to nothing
POLL_INTERVAL = 0.002
BATCH_ABOVE_RANKS = 64
HEARTBEAT_LOST = 120.0
POISON_ATTEMPTS = 2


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
            hint = ("start it with 'srun --mpi=pmi2' (or mpiexec inside the job)" if name.startswith("SLURM")
                    else "the MPI that started it is not the one mpi4py uses")
            return (f"mis-launched: {name}={value} tasks but this MPI communicator has {size} rank(s), so "
                    f"{value} independent copies would run the same sweep; {hint}")
    procid = env.get("SLURM_PROCID")
    if procid and procid.isdigit() and size == 1 and int(procid) > 0:
        return (f"mis-launched: SLURM_PROCID={procid} but MPI rank {rank} of {size}; start it with "
                f"'srun --mpi=pmi2'")
    return None


class Progress:
    """Points done / total, failures, elapsed, ETA on stderr (a line a minute off a terminal)."""

    def __init__(self, total: int, already: int, enabled: bool):
        self.total = total
        self.done = already
        self.failed = 0
        self.start = time.time()
        self.session_done = 0
        self.tty = sys.stderr.isatty()
        self.enabled = enabled
        self.last = 0.0

    def update(self, failed: bool, force: bool = False) -> None:
        self.done += 1
        self.session_done += 1
        self.failed += int(failed)
        self.show(force)

    def show(self, force: bool = False) -> None:
        if not self.enabled:
            return
        now = time.time()
        if not force and now - self.last < (0.5 if self.tty else 60.0):
            return
        self.last = now
        elapsed = now - self.start
        left = self.total - self.done
        eta = f"{elapsed / self.session_done * left:.0f} s" if self.session_done else "-"
        line = (f"sweep: {self.done}/{self.total} points, {self.failed} failed, elapsed {elapsed:.0f} s, "
                f"ETA {eta}")
        sys.stderr.write(("\r" + line + " ") if self.tty else line + "\n")
        sys.stderr.flush()

    def close(self) -> None:
        if self.enabled and self.tty:
            sys.stderr.write("\n")


class _Coordinator:
    """State shared by rank 0's threads: the queue, the store, the stop flag."""

    def __init__(self, sweep: Sweep, store: Store, order: list[int], attempts: dict, progress: Progress,
                 grace: float):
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
            index = self.queue.pop(pick)
            point = self.sweep.points[index]
            self.attempts[point.id] = self.attempts.get(point.id, 0) + 1
            self.store.record_attempt(point, rank, host, pid)  # before it runs: the poison rule
            self.running[rank] = index
            return index

    def finish(self, index: int, row: dict, positions, rank: int, host: str) -> None:
        point = self.sweep.points[index]
        with self.lock:
            self.running.pop(rank, None)
            self.store.write_row(point, row, positions, rank, host, self.attempts.get(point.id, 1))
            bad = row["status"] != "done"
            self.failed += int(bad)
            self.finished += 1
            self.progress.update(bad)
            if bad and row["status"] == "failed":
                sys.stderr.write(f"\nsweep: point {point.index} ({point.id}) failed: {row['message']}\n")

    def request_stop(self, why: str) -> None:
        if not self.stopping.is_set():
            self.stop_time = time.time()
            self.stopping.set()
            sys.stderr.write(f"\nsweep: {why}: no more points are handed out; in-flight points may finish "
                             f"within {self.grace:g} s\n")
            sys.stderr.flush()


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
            row = {"point_id": p.id, "status": "failed", "version": code_version(),
                   "message": f"killed its process {attempts[p.id]} times (started, never finished); "
                              f"rerun with --retry-failed after fixing the cause"}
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
    from solver.scene import apply_overrides, scene_from_dict

    base = apply_overrides(sweep.base_dict, {"duration": 1e-4, "budget.max_steps": 2})
    scene = scene_from_dict(base)
    if scene.particles.generator == "rsa-sphere":
        scene = scene.replace(**{"particles.count": min(scene.particles.count, 20)})
    solver.run(scene)


def _inject_fault(point) -> None:
    """Testing aid: ``SWEEP_KILL_POINT=<index or id>`` makes the process SIGKILL itself when
    it starts that point (to test the poison-point rule and resume after kill -9)."""
    target = os.environ.get("SWEEP_KILL_POINT")
    if target and target in (str(point.index), point.id):
        os.kill(os.getpid(), signal.SIGKILL)


def _run(sweep: Sweep, index: int):
    point = sweep.points[index]
    _inject_fault(point)
    return run_point(point, sweep.base_dict)


def run_sweep(sweep_path: str, out: str, force: bool = False, retry_failed: bool = False,
              threads: int = 1, progress: bool = True, grace: float = 60.0, only: int | None = None,
              flush_interval: float | None = None) -> int:
    comm = _comm()
    size = comm.Get_size() if comm is not None else 1
    rank = comm.Get_rank() if comm is not None else 0
    # A stop request can come while the sweep still loads, plans or compiles (a minute on a
    # cold cache): remember it from now on (after MPI's own handlers are installed), and let
    # the lead act on it as soon as it starts handing out points.
    early_stop: list[str] = []
    for sig in (signal.SIGTERM, signal.SIGUSR1):
        signal.signal(sig, lambda signum, frame: early_stop.append(signal.Signals(signum).name))

    def refuse(message: str) -> int:
        if rank == 0:
            sys.stderr.write(f"error: {' '.join(message.split())}\n")
        return EXIT_REFUSED

    problem = launch_problem(size, rank)
    if problem:
        return refuse(problem)
    try:
        sweep = load_sweep(sweep_path)
    except SweepError as exc:
        return refuse(str(exc))
    from solver.kernels.jit import set_threads

    set_threads(threads)

    lock = LockFile(out)
    store = None
    plan_ok, message = True, ""
    order: list[int] = []
    attempts: dict = {}
    already = 0
    if rank == 0:
        try:
            if not Path(out).resolve().parent.is_dir():
                raise SweepError(f"--out '{out}': its folder does not exist")
            check_base_scene(sweep)
            lock.acquire()
            store = Store(out, sweep, force=force)
            # batch the writes only where one writer could not keep up with every rank; after
            # an unclean end write each attempt at once, so the poison rule sees every start
            auto = 0.0 if size <= BATCH_ABOVE_RANKS else 1.0
            interval = auto if flush_interval is None else flush_interval
            store.flush_interval = 0.0 if store.last_run_unclean() else interval
            order, attempts, already = _plan(sweep, store, retry_failed, only)
        except SweepError as exc:
            plan_ok, message = False, str(exc)
            if store is not None:
                store.close()
            lock.release()
    if comm is not None:
        plan_ok = comm.bcast(plan_ok, root=0)
    if not plan_ok:
        return refuse(message)

    # compile once on rank 0, then the others load the cached kernels
    if rank == 0:
        _warm_up(sweep)
    hosts = [socket.gethostname()]
    if comm is not None:
        comm.Barrier()
        if rank != 0:
            _warm_up(sweep)
        hosts = comm.gather(socket.gethostname(), root=0)
    try:
        if rank != 0:
            return _worker(comm, sweep)
        return _lead(comm, sweep, store, lock, order, attempts, already, size, progress, grace, hosts,
                     early_stop)
    except Exception as exc:  # an internal error must not leave the other ranks waiting
        import traceback

        traceback.print_exc()
        sys.stderr.write(f"error: sweep rank {rank} stopped on an internal error: {exc}\n")
        if rank == 0 and store is not None:
            store.close()
            lock.release()
        if comm is not None and size > 1:
            comm.Abort(EXIT_FAILED_POINTS)
        return EXIT_FAILED_POINTS


def _worker(comm, sweep: Sweep) -> int:
    from mpi4py import MPI

    host, pid = socket.gethostname(), os.getpid()
    signal.signal(signal.SIGTERM, lambda *a: None)  # the lead decides; finish the point in hand
    signal.signal(signal.SIGUSR1, lambda *a: None)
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
            row, positions = _run(sweep, index)
        finally:
            beating.set()
            beat.join()
        comm.send((index, row, positions, host, pid), dest=0, tag=TAG_READY)
    return EXIT_OK


def _heartbeat(comm, stop: threading.Event) -> None:
    while not stop.wait(HEARTBEAT_EVERY):
        comm.send(None, dest=0, tag=TAG_BEAT)


def _serve(comm, coord: _Coordinator, workers: int) -> None:
    """Rank 0's coordinator thread: answer requests, write rows, watch for lost ranks."""
    from mpi4py import MPI

    status = MPI.Status()
    active = workers
    in_flight: dict[int, int] = {}
    heard: dict[int, float] = {}
    waiting: dict[int, tuple] = {}
    while active > 0:
        if comm.Iprobe(source=MPI.ANY_SOURCE, tag=MPI.ANY_TAG, status=status):
            source, tag = status.Get_source(), status.Get_tag()
            msg = comm.recv(source=source, tag=tag)
            heard[source] = time.time()
            if tag == TAG_BEAT:
                continue
            index, row, positions, host, pid = msg
            if index is not None:
                in_flight.pop(source, None)
                coord.finish(index, row, positions, source, host)
            nxt = coord.next_point(source, host, pid)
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
        if coord.store is not None and coord.store.flush_interval > 0:
            with coord.lock:
                if coord.store is not None:
                    coord.store.maybe_flush()
        for source, (host, pid) in list(waiting.items()):
            nxt = coord.next_point(source, host, pid)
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
                sys.stderr.write(f"\nsweep: rank {source} silent for {HEARTBEAT_LOST:g} s, declared lost; "
                                 f"its point {lost} is left for a resume\n")
                active -= 1


def _lead(comm, sweep, store: Store, lock: LockFile, order, attempts, already, size, show, grace,
          hosts, early_stop=()) -> int:
    progress = Progress(len(sweep.points), already, show)
    coord = _Coordinator(sweep, store, order, attempts, progress, grace)
    store.begin_run({"mpi_size": size, "hosts": sorted(set(hosts)), "ranks_per_host": _count(hosts),
                     "job_id": os.environ.get("SLURM_JOB_ID", ""),
                     "command": " ".join(sys.argv), "code_version": code_version(),
                     **library_versions(), "planned": len(order), "already_done": already})

    def on_signal(signum, frame):
        coord.request_stop(f"received {signal.Signals(signum).name}")

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGUSR1, signal.SIGINT)}
    if early_stop:
        coord.request_stop(f"received SIG{early_stop[0]} while starting")
    server = None
    if comm is not None and size > 1:
        server = threading.Thread(target=_serve, args=(comm, coord, size - 1), daemon=True)
        server.start()
    watchdog = threading.Thread(target=_grace_watch, args=(coord, store, lock), daemon=True)
    watchdog.start()
    host, pid = socket.gethostname(), os.getpid()
    progress.show(force=True)
    while True:
        index = coord.next_point(0, host, pid)
        if index is None:
            break
        if index == coord.WAIT:
            time.sleep(0.05)
            continue
        row, positions = _run(sweep, index)
        coord.finish(index, row, positions, 0, host)
    if server is not None:
        while server.is_alive():
            server.join(timeout=0.5)
    for s, h in old.items():
        signal.signal(s, h)
    progress.close()
    remaining = len(coord.queue)
    checkpointed = coord.stopping.is_set() and (remaining > 0 or coord.lost)
    outcome = "checkpointed" if checkpointed else ("completed" if not coord.lost else "ranks lost")
    with coord.lock:
        latest = store.latest_status()
        not_done = sum(latest.get(p.id) != "done" for p in sweep.points)
        store.end_run(outcome, {"finished": coord.finished, "failed": coord.failed, "left": remaining,
                                "lost_ranks": coord.lost, "not_done_in_file": not_done})
        store.close()
        coord.store = None
    lock.release()
    sys.stderr.write(f"sweep: {outcome}: {coord.finished} points this run ({coord.failed} not done), "
                     f"{remaining} left; results in {store.path}\n")
    if coord.lost and comm is not None:
        comm.Abort(EXIT_CHECKPOINT)  # a lost rank would hang MPI_Finalize
    if checkpointed:
        return EXIT_CHECKPOINT
    return EXIT_FAILED_POINTS if not_done else EXIT_OK


def _grace_watch(coord: _Coordinator, store: Store, lock: LockFile) -> None:
    """After a stop request, leave at the end of the grace period even if rank 0's own
    point is still running: flush, close, release the lock, exit 'checkpointed'."""
    coord.stopping.wait()
    deadline = coord.stop_time + coord.grace
    while time.time() < deadline:
        time.sleep(0.2)
        if coord.store is None:
            return
    with coord.lock:
        if coord.store is None:
            return
        for index in coord.running.values():
            store.record_abandoned(coord.sweep.points[index])
        store.end_run("checkpointed", {"finished": coord.finished,
                                       "abandoned": sorted(coord.running.values())})
        store.close()
        coord.store = None
    lock.release()
    sys.stderr.write("sweep: checkpointed (grace period over, in-flight points abandoned)\n")
    sys.stderr.flush()
    os._exit(EXIT_CHECKPOINT)


def _count(hosts: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for h in hosts:
        out[h] = out.get(h, 0) + 1
    return out
