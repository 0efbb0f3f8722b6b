"""Sweep throughput and a replay of the schedule at scale (figures, never asserted).

``python -m sweep.bench [--json] [--sweep FILE]``:

1. runs the quick paper sweep (``examples/paper-quick.toml``, 12 points: 6 per rank on 2)
   on 1 and on 2 ranks with ``mpiexec`` (three interleaved repeats each, medians), and
   reports points per minute and the parallel
   efficiency (T1 / (2 T2)), both for the work phase (from the run's start record to its
   end: what more points amortise) and for the whole command (start-up and warm-up
   included);
2. measures the writing rank's cost per finished point: appending and flushing one row
   (with its positions and its attempt record), and the same batched per second;
3. replays the measured per-point costs through the scheduler for 64 to 4096 ranks, 10
   points per rank (a simulation of the schedule, not of the physics): dynamic assignment
   (longest expected first, one point per request, a dispatch latency, rank 0 computing
   and writing) against static round-robin assignment, with per-row flushes and with
   batched flushes; efficiency = total work / (ranks x makespan).
"""

from __future__ import annotations

import argparse
import heapq
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DISPATCH_LATENCY = 0.003  # s: the coordinator polls every 2 ms, plus the message itself


def _launch(sweep_file: Path, out: Path, ranks: int) -> float:
    mpiexec = shutil.which("mpiexec", path=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    cmd = [
        mpiexec,
        "-n",
        str(ranks),
        sys.executable,
        "-m",
        "sweep",
        "run",
        str(sweep_file),
        "--out",
        str(out),
        "--quiet",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    start = time.perf_counter()
    subprocess.run(["timeout", "-k", "5", "3600", *cmd], check=True, env=env, capture_output=True)
    return time.perf_counter() - start


def _work_phase(out: Path) -> float:
    import h5py

    with h5py.File(out, "r") as f:
        run = json.loads(f["runs"][f["runs"].shape[0] - 1])
    return run["end"] - run["start"]


def throughput(sweep_file: Path, repeats: int = 3) -> dict:
    from .frame import load

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        # one throw-away run so the timed runs find the numba cache warm, then 1 and 2 ranks
        # interleaved, three times each (medians: the machine is shared and noisy)
        _launch(sweep_file, tmp / "warm.h5", 1)
        runs = {1: [], 2: []}
        for rep in range(repeats):
            for ranks in (1, 2):
                out = tmp / f"r{ranks}-{rep}.h5"
                wall = _launch(sweep_file, out, ranks)
                runs[ranks].append((_work_phase(out), wall))
        (work1, wall1), (work2, wall2) = (tuple(np.median(np.array(runs[r]), axis=0)) for r in (1, 2))
        frame = load(tmp / "r1-0.h5")
        costs = frame["wall_time_s"].to_numpy()
        estimates = _estimates(sweep_file, frame["point_id"].tolist())
        write = write_costs(sweep_file, tmp)
    points = len(costs)
    return {
        "points": points,
        "points_per_rank_on_2": points / 2,
        "one_rank": {"work_s": work1, "command_s": wall1, "points_per_minute": 60 * points / work1},
        "two_ranks": {"work_s": work2, "command_s": wall2, "points_per_minute": 60 * points / work2},
        "efficiency_2_ranks_work": work1 / (2 * work2),
        "efficiency_2_ranks_command": wall1 / (2 * wall2),
        "repeats": repeats,
        "point_costs_s": costs.tolist(),
        "point_estimates": estimates,
        "write": write,
    }


def _estimates(sweep_file: Path, ids: list[str]) -> list[float]:
    from .grid import load_sweep

    sweep = load_sweep(sweep_file)
    by_id = {p.id: sweep.cost_estimate(p) for p in sweep.points}
    return [by_id[i] for i in ids]


def write_costs(sweep_file: Path, tmp: Path, rows: int = 200) -> dict:
    """Seconds of the writing rank per finished point: row + positions + attempt record."""
    from .grid import load_sweep
    from .point import RESULT_FLOATS
    from .store import Store

    sweep = load_sweep(sweep_file)
    row = {k: 1.0 for k in RESULT_FLOATS} | {"status": "done", "message": "", "version": "bench"}
    positions = np.random.default_rng(0).random((300, 3))
    out = {}
    for label, interval in (("per_row_flush", 0.0), ("batched_1s", 1.0)):
        store = Store(tmp / f"write-{label}.h5", sweep)
        store.flush_interval = interval
        start = time.perf_counter()
        for k in range(rows):
            point = sweep.points[k % len(sweep.points)]
            store.record_attempt(point, 1, "host", 1)
            store.write_row(point, row, positions, 1, "host", 1)
        store.maybe_flush(force=True)
        out[label] = (time.perf_counter() - start) / rows
        store.close()
    out["positions_per_point"] = positions.shape[0]
    return out


def replay(
    costs: np.ndarray,
    estimates: np.ndarray,
    ranks: int,
    per_rank: int,
    write_cost: float,
    dynamic: bool,
    seed: int = 0,
) -> dict:
    """Simulated makespan of ``ranks * per_rank`` points drawn from the measured costs."""
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(costs), ranks * per_rank)
    cost = costs[pick] * rng.uniform(0.9, 1.1, pick.size)  # no two points cost exactly the same
    est = estimates[pick]
    total = float(cost.sum())
    if not dynamic:
        loads = np.zeros(ranks)
        for k in range(pick.size):  # round-robin in definition order
            loads[k % ranks] += cost[k] + write_cost / ranks * 0  # workers do not write
        # the writer's work lands on rank 0
        loads[0] += write_cost * pick.size
        makespan = float(loads.max())
        return {"makespan_s": makespan, "efficiency": total / (ranks * makespan)}
    order = list(np.argsort(-est, kind="stable"))
    writer_free = 0.0
    rank0_extra = 0.0
    events: list[tuple[float, int]] = [(0.0, r) for r in range(ranks)]
    heapq.heapify(events)
    finish_last = 0.0
    while order:
        t, r = heapq.heappop(events)
        k = order.pop(0)
        start = t + (0.0 if r == 0 else DISPATCH_LATENCY)
        end = start + cost[k]
        # the writer (on rank 0) serves results in arrival order; its busy time delays rank 0
        begin_write = max(end, writer_free)
        writer_free = begin_write + write_cost
        rank0_extra += write_cost
        finish_last = max(finish_last, writer_free)
        heapq.heappush(events, (end + (rank0_extra if r == 0 else 0.0), r))
        if r == 0:
            rank0_extra = 0.0
    makespan = max(finish_last, max(t for t, _ in events))
    return {"makespan_s": makespan, "efficiency": total / (ranks * makespan)}


def replay_table(costs, estimates, write: dict, per_rank: int = 10) -> list[dict]:
    rows = []
    for ranks in (64, 256, 1024, 4096):
        row = {"ranks": ranks, "points": ranks * per_rank}
        for label, wc in (("per_row_flush", write["per_row_flush"]), ("batched_1s", write["batched_1s"])):
            row[f"dynamic_{label}"] = replay(costs, estimates, ranks, per_rank, wc, True)["efficiency"]
            row[f"static_{label}"] = replay(costs, estimates, ranks, per_rank, wc, False)["efficiency"]
        rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sweep.bench")
    p.add_argument("--json", action="store_true")
    p.add_argument("--sweep", default=str(ROOT / "examples" / "paper-quick.toml"))
    args = p.parse_args(argv)
    tp = throughput(Path(args.sweep))
    costs = np.asarray(tp["point_costs_s"])
    est = np.asarray(tp["point_estimates"])
    table = replay_table(costs, est, tp["write"])
    out = {**tp, "replay": table}
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"quick sweep, {tp['points']} points ({tp['points_per_rank_on_2']:g} per rank on 2 ranks), "
        f"point cost {costs.min():.2f}-{costs.max():.2f} s (median {np.median(costs):.2f} s):"
    )
    for label in ("one_rank", "two_ranks"):
        r = tp[label]
        print(
            f"  {label.replace('_', ' '):9s}: work {r['work_s']:6.2f} s "
            f"({r['points_per_minute']:.0f} points/min), whole command {r['command_s']:.2f} s"
        )
    print(
        f"  parallel efficiency on 2 ranks: work phase {100 * tp['efficiency_2_ranks_work']:.1f} %, "
        f"whole command {100 * tp['efficiency_2_ranks_command']:.1f} %"
    )
    w = tp["write"]
    print(
        f"writing rank, per finished point: {1e3 * w['per_row_flush']:.2f} ms flushed per row, "
        f"{1e3 * w['batched_1s']:.3f} ms batched"
    )
    print("replay, 10 points per rank, efficiency (%):")
    print("   ranks   dynamic/row-flush   dynamic/batched   static/row-flush   static/batched")
    for r in table:
        print(
            f"  {r['ranks']:6d}   {100 * r['dynamic_per_row_flush']:17.1f}   "
            f"{100 * r['dynamic_batched_1s']:15.1f}   {100 * r['static_per_row_flush']:16.1f}   "
            f"{100 * r['static_batched_1s']:14.1f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
