"""Benchmarks of the solver (figures and ratios measured in one run, never asserted).

``python -m solver.bench [--json] [--quick] [--skip-paper]`` prints, side by side:

1. the near-field kernel at N = 1000 and 4000 in ns per ordered pair, with REBOUND's C
   direct summation and a NumPy broadcast measured in the same run (``bench_kernels``);
2. the whole ``cluster-impact`` scene (E = (1000, 0, 0), 1 s; 0.2 s with ``--quick``) with
   the preset's default (the accurate setting), the impulse model at dt_max (setting
   ``impulse``) and the paper's scheme taken literally: wall and CPU time, accepted
   and rejected steps, iterations, force evaluations and the split of the time (near-field
   kernel, contact detection, contact solve, the rest);
3. the JIT cost: a first process with an empty numba cache (cold compile) and a second one
   with the cache warm (it must compile nothing), each minus a process that only imports
   numpy, numba and h5py;
4. soft contacts: the sub-step on a loaded 1000-particle block (ns per particle per
   sub-step), LIGGGHTS on the same deposit where it is installed;
5. the near-field force evaluation from N = 10^3 to 10^6, direct sum against the tree at
   the theta of a 1e-3 median error, with REBOUND's tree gravity at equal error
   (``bench_tree``; ``--tree-max-n`` bounds it).

Machines are shared and noisy: kernel figures are medians of interleaved repeats; the scene
runs once each (minutes); quote ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .scene import load_setting

#: the paper's scheme taken literally (docs/model.md §3 and 4): the named setting
PAPER_LITERAL = load_setting("paper-literal")
#: the impulse model at dt_max with its step limits (the named setting)
IMPULSE = load_setting("impulse")

_WARM_CODE = """
import time
t0 = time.perf_counter()
import solver
from numba.core.registry import CPUDispatcher
import gc
for name, over in (("cluster-impact", {"particles.count": 30, "duration": 0.003}),
                   ("gyration", {"duration": 0.01}), ("spring-pair", {"duration": 0.01}),
                   ("stack", {"duration": 0.01}), ("head-on", {"duration": 0.01})):
    solver.run(solver.load_scene(name, over))
misses = sum(sum(d.stats.cache_misses.values()) for d in gc.get_objects()
             if isinstance(d, CPUDispatcher) and d.__module__.startswith("solver"))
print(time.perf_counter() - t0, misses)
"""

_BASE_CODE = """
import time
t0 = time.perf_counter()
import numpy, numba, h5py
print(time.perf_counter() - t0, 0)
"""


def _python(code: str, cache_dir: str) -> tuple[float, float, int]:
    """(process wall time, in-process time, cache misses) of a fresh interpreter."""
    env = {
        **os.environ,
        "NUMBA_CACHE_DIR": cache_dir,
        "PYTHONPATH": str(Path(__file__).resolve().parent.parent),
    }
    start = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True, timeout=1800
    ).stdout.split()
    return time.perf_counter() - start, float(out[0]), int(out[1])


def jit_cost() -> dict:
    with tempfile.TemporaryDirectory() as cache:
        base = min(_python(_BASE_CODE, cache)[0] for _ in range(3))
        cold = _python(_WARM_CODE, cache)
        warm = [_python(_WARM_CODE, cache) for _ in range(3)]
    warm_wall = sorted(w[0] for w in warm)[1]
    return {
        "baseline_process_s": base,
        "cold_process_s": cold[0],
        "cold_compile_s": cold[0] - base,
        "cached_process_s": warm_wall,
        "cached_start_s": warm_wall - base,
        "cached_cache_misses": max(w[2] for w in warm),
        "note": "each process imports solver and runs five tiny scenes touching every kernel",
    }


def scene_benchmark(duration: float, overrides: dict | None = None) -> dict:
    import solver

    scene = solver.load_scene(
        "cluster-impact", {"field.E": [1000.0, 0.0, 0.0], "duration": duration, **(overrides or {})}
    )
    # warm the kernels of this setting (compile or load from the cache) outside the timing
    solver.run(scene.replace(**{"duration": 0.002}))
    start, cpu_start = time.perf_counter(), time.process_time()
    result = solver.run(scene)
    wall, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    t = result.timing
    return {
        "status": result.status,
        "message": result.message,
        "wall_s": wall,
        "cpu_s": cpu,
        "accepted": result.steps["accepted"],
        "rejected": result.steps["rejected"],
        "iterations": result.steps["iterations"],
        "iterations_per_attempt": result.steps["iterations_mean"],
        "force_evaluations": result.steps["force_evaluations"],
        "contact_passes_mean": result.steps["contact_passes_mean"],
        "near_field_kernel_s": t["near_field_kernel_s"],
        "contact_detection_s": t["contact_detection_s"],
        "contact_solve_s": t["contact_solve_s"],
        "rest_s": t["rest_s"],
        "outside_kernel_fraction": t["outside_kernel_fraction"],
        "max_pair_overlap": result.overlap["run_max_pair_overlap"],
        "final_max_pair_overlap": result.overlap["final_max_pair_overlap"],
        "max_wall_penetration": result.overlap["run_max_wall_penetration"],
        "fom": {k: result.fom[k] for k in ("deposition_fraction", "mean_x", "var_x", "mean_d", "var_d")},
        "simulated_s": result.t,
    }


def contact_substep_benchmark(side: int = 10, repeats: int = 5) -> dict:
    """ns per particle per sub-step of the soft contacts on a loaded deposit.

    A block of side^3 spheres (a = 0.05 m) on a simple cubic lattice, overlapping their
    neighbours and the wall by 1e-5 of a radius (the order of their static loads, q E per
    layer over k_n, so the block stays together) and pressed on the wall by q E = 10^4 N:
    six contacts per interior particle (the issue asks for about 6), at the stiffness of
    1 % overlap at 50 m/s and its sub-step (t_c / 40). Median of ``repeats`` timings of
    200 sub-steps each, in CPU time of the one thread (the wall time is reported beside).
    """
    import numpy as np

    import solver
    from solver.contacts.soft import SoftContacts
    from solver.state import initial_state

    a = 0.05
    squeeze = 1e-5
    gap = 2 * a * (1 - squeeze)
    grid = np.arange(side) * gap
    x, y, z = np.meshgrid(
        6.0 - a * (1 - squeeze) - grid, grid - grid.mean(), grid - grid.mean(), indexing="ij"
    )
    n = side**3
    scene = solver.load_scene(
        "cluster-impact",
        {
            "particles.count": n,
            "particles.sphere_radius": 2.0,
            "field.E": [1e4, 0, 0],
            "contact.model": "soft",
            "integrator.method": "respa",
            "contact.approach_speed": 50.0,
            "contact.max_overlap": 0.01,
            "contact.substep_fraction": 0.025,
        },
    )
    state = initial_state(scene)
    state.R = np.ascontiguousarray(np.vstack([x.ravel(), y.ravel(), z.ravel()]))
    state.V = np.zeros_like(state.R)
    model = SoftContacts(scene, state)
    R, V = state.R.copy(), state.V.copy()
    model.advance(state, R, V, 10 * model.substep)  # compile or load, and settle the first forces
    contacts = (2 * int(np.count_nonzero(model.p_active)) + int(np.count_nonzero(model.w_active))) / n
    times, cpu_times = [], []
    for _ in range(repeats):
        R, V = state.R.copy(), state.V.copy()
        before = model.substeps_done
        t0, c0 = time.perf_counter(), time.process_time()
        model.advance(state, R, V, 200 * model.substep)
        per = (model.substeps_done - before) * n / 1e9
        times.append((time.perf_counter() - t0) / per)
        cpu_times.append((time.process_time() - c0) / per)
    return {
        "particles": n,
        "contacts_per_particle": contacts,
        "substep_s": model.substep,
        "stiffness_n_per_m": model.k_n,
        # CPU time of the one thread: on a shared machine the wall time counts the waits too
        "ns_per_particle_substep": float(np.median(cpu_times)),
        "wall_ns_per_particle_substep": float(np.median(times)),
        "all_ns": sorted(cpu_times),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m solver.bench", description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="0.2 s of the scene instead of 1 s")
    p.add_argument("--skip-paper", action="store_true", help="leave out the paper-literal scheme")
    p.add_argument("--skip-soft", action="store_true", help="leave out the soft-contact benchmarks")
    p.add_argument("--tree-max-n", type=int, default=1_000_000, help="largest N of the tree table (0: none)")
    args = p.parse_args(argv)
    from .bench_kernels import kernel_benchmark
    from .kernels.jit import set_threads

    set_threads(1)
    duration = 0.2 if args.quick else 1.0
    kernels = kernel_benchmark(sizes=(1000, 4000))
    # the preset's default is the accurate setting (README "Which setting for which scene")
    default = scene_benchmark(duration)
    impulse = scene_benchmark(duration, IMPULSE)
    paper = None if args.skip_paper else scene_benchmark(duration, PAPER_LITERAL)
    substep = None if args.skip_soft else contact_substep_benchmark()
    liggghts = None if args.skip_soft else _liggghts_ns()
    jit = jit_cost()
    tree = None
    if args.tree_max_n:
        from .bench_tree import SIZES, scaling_benchmark

        tree = scaling_benchmark(tuple(n for n in SIZES if n <= args.tree_max_n))
    out = {
        "kernel_ns_per_pair": kernels["kernel_ns_per_pair"],
        "rebound_ns_per_pair": kernels["rebound_ns_per_pair"],
        "numpy_ns_per_pair": kernels["numpy_ns_per_pair"],
        "rebound_over_kernel": kernels["rebound_ns_per_pair"] / kernels["kernel_ns_per_pair"],
        "kernels": kernels,
        "scene_duration_s": duration,
        "scene_wall_s": default["wall_s"],
        "scene_outside_kernel_fraction": default["outside_kernel_fraction"],
        "scene_default": default,
        "scene_impulse": impulse,
        "scene_paper_literal": paper,
        "paper_over_default": None if paper is None else paper["wall_s"] / default["wall_s"],
        "impulse_over_default": impulse["wall_s"] / default["wall_s"],
        "contact_substep": substep,
        "contact_substep_ns_per_particle": None if substep is None else substep["ns_per_particle_substep"],
        "accurate_scene_wall_s": default["wall_s"],
        "accurate_scene_cpu_s": default["cpu_s"],
        "liggghts_ns_per_particle_step": liggghts,
        "cached_start_s": jit["cached_start_s"],
        "jit": jit,
        "tree_scaling": tree,
        "tree_ns_per_particle_1e5": None if tree is None else tree["tree_ns_per_particle_1e5"],
        "tree_crossover_n": None if tree is None else tree["tree_crossover_n"],
        "cpu": _cpu(),
    }
    if args.json:
        print(json.dumps(out, default=str))
        return 0
    print(f"CPU: {out['cpu']}")
    print("near-field kernel, ns per ordered pair (one thread, float64, median of interleaved repeats):")
    for n, row in kernels["sizes"].items():
        numpy_ns = row.get("numpy_ns_per_pair")
        numpy_txt = f"{numpy_ns:8.1f}" if isinstance(numpy_ns, float) else "  skipped"
        print(
            f"  N = {n:5}: solver {row['kernel_ns_per_pair']:6.3f}   REBOUND basic "
            f"{row['rebound_ns_per_pair']:6.3f} "
            f"({row['rebound_ns_per_pair'] / row['kernel_ns_per_pair']:.1f}x)"
            f"   NumPy {numpy_txt}"
        )
    print(f"cluster-impact, E = (1000, 0, 0), {duration:g} s simulated (one core):")
    for label, row in (("default", default), ("impulse", impulse), ("paper-literal", paper)):
        if row is None:
            continue
        print(
            f"  {label:13s} {row['status']:7s} wall {row['wall_s']:7.2f} s (CPU {row['cpu_s']:.2f} s)  "
            f"steps {row['accepted']} accepted / {row['rejected']} rejected, "
            f"{row['force_evaluations']} force evaluations"
        )
        print(
            f"  {'':13s} time: near field {row['near_field_kernel_s']:.2f} s, contact detection "
            f"(neighbour list) {row['contact_detection_s']:.2f} s, contacts (sub-steps) "
            f"{row['contact_solve_s']:.2f} s, rest {row['rest_s']:.2f} s; "
            f"overlap max {row['max_pair_overlap']:.3g}, final {row['final_max_pair_overlap']:.3g} radii"
        )
    print(
        "  wall time over the default's: impulse "
        f"{out['impulse_over_default']:.2f}"
        + ("" if paper is None else f", paper-literal {out['paper_over_default']:.2f}")
        + " (neither is accurate: README 'Which setting for which scene')"
    )
    if substep is not None:
        print(
            f"soft contact sub-step, {substep['particles']} particles, "
            f"{substep['contacts_per_particle']:.1f} "
            f"contacts per particle: {substep['ns_per_particle_substep']:.1f} ns per particle per sub-step"
            + (
                f" (LIGGGHTS, same particles, k_n and step: {liggghts:.1f} ns per particle-step, ratio "
                f"{liggghts / substep['ns_per_particle_substep']:.2f})"
                if liggghts
                else " (LIGGGHTS not installed)"
            )
        )
    print(
        f"JIT: cold compile {jit['cold_compile_s']:.1f} s; a second process with the cache warm adds "
        f"{jit['cached_start_s']:.2f} s and compiles {jit['cached_cache_misses']} functions"
    )
    if tree is not None:
        from .bench_tree import _num, table

        print("near-field force evaluation, direct against the tree (CPU s, one thread):")
        for line in table(tree):
            print("  " + line)
        cross = tree["tree_crossover_n"]
        print(
            f"  slopes: tree {_num(tree['tree_slope'])}, direct {_num(tree['direct_slope'])}; crossover "
            + (f"N ~ {cross:.0f}" if cross else "none found")
        )
    return 0


def _liggghts_ns() -> float | None:
    """LIGGGHTS on the same kind of deposit, ns per particle-step, where it is installed."""
    try:
        from verify.liggghts_bench import liggghts_ns_per_particle_step
    except ImportError:
        return None
    try:
        return liggghts_ns_per_particle_step()
    except Exception:  # not installed, or it failed: the benchmark says so, it does not stop
        return None


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip() + f" ({os.cpu_count()} cores)"
    except OSError:
        pass
    import platform

    return platform.processor() or "unknown"


if __name__ == "__main__":
    sys.exit(main())
