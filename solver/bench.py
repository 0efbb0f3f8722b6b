"""Benchmarks of the solver (figures and ratios measured in one run, never asserted).

``python -m solver.bench [--json] [--quick] [--skip-paper]`` prints, side by side:

1. the near-field kernel at N = 1000 and 4000 in ns per ordered pair, with REBOUND's C
   direct summation and a NumPy broadcast measured in the same run (``bench_kernels``);
2. the whole ``cluster-impact`` scene (E = (1000, 0, 0), 1 s; 0.2 s with ``--quick``) for
   the default integrator and for the paper's scheme taken literally: wall time, accepted
   and rejected steps, iterations, force evaluations and the split of the time (near-field
   kernel, contact detection, contact solve, the rest);
3. the JIT cost: a first process with an empty numba cache (cold compile) and a second one
   with the cache warm (it must compile nothing), each minus a process that only imports
   numpy, numba and h5py.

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

#: the paper's scheme taken literally (MODEL.md 3 and 4): the named setting
PAPER_LITERAL = load_setting("paper-literal")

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
    env = {**os.environ, "NUMBA_CACHE_DIR": cache_dir,
           "PYTHONPATH": str(Path(__file__).resolve().parent.parent)}
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                         check=True, timeout=1800).stdout.split()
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

    scene = solver.load_scene("cluster-impact", {"field.E": [1000.0, 0.0, 0.0], "duration": duration,
                                                 **(overrides or {})})
    # warm the kernels of this setting (compile or load from the cache) outside the timing
    solver.run(scene.replace(**{"duration": 0.002}))
    start = time.perf_counter()
    result = solver.run(scene)
    wall = time.perf_counter() - start
    t = result.timing
    return {
        "status": result.status,
        "message": result.message,
        "wall_s": wall,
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m solver.bench", description=__doc__.split("\n")[0])
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quick", action="store_true", help="0.2 s of the scene instead of 1 s")
    p.add_argument("--skip-paper", action="store_true", help="leave out the paper-literal scheme")
    args = p.parse_args(argv)
    from .bench_kernels import kernel_benchmark
    from .kernels.jit import set_threads

    set_threads(1)
    duration = 0.2 if args.quick else 1.0
    kernels = kernel_benchmark(sizes=(1000, 4000))
    default = scene_benchmark(duration)
    paper = None if args.skip_paper else scene_benchmark(duration, PAPER_LITERAL)
    jit = jit_cost()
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
        "scene_paper_literal": paper,
        "paper_over_default": None if paper is None else paper["wall_s"] / default["wall_s"],
        "cached_start_s": jit["cached_start_s"],
        "jit": jit,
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
        print(f"  N = {n:5}: solver {row['kernel_ns_per_pair']:6.3f}   REBOUND basic "
              f"{row['rebound_ns_per_pair']:6.3f} "
              f"({row['rebound_ns_per_pair'] / row['kernel_ns_per_pair']:.1f}x)"
              f"   NumPy {numpy_txt}")
    print(f"cluster-impact, E = (1000, 0, 0), {duration:g} s simulated:")
    for label, row in (("default", default), ("paper-literal", paper)):
        if row is None:
            continue
        print(f"  {label:13s} {row['status']:7s} wall {row['wall_s']:7.2f} s  steps {row['accepted']} "
              f"accepted / {row['rejected']} rejected, {row['iterations_per_attempt']:.2f} iterations "
              f"per attempt, {row['force_evaluations']} force evaluations")
        print(f"  {'':13s} time: kernel {row['near_field_kernel_s']:.2f} s, detection "
              f"{row['contact_detection_s']:.2f} s, contact solve {row['contact_solve_s']:.2f} s, rest "
              f"{row['rest_s']:.2f} s ({100 * row['outside_kernel_fraction']:.0f} % outside the kernel); "
              f"overlap max {row['max_pair_overlap']:.3g}, final {row['final_max_pair_overlap']:.3g} radii")
    if paper is not None:
        print(f"  paper-literal / default wall time: {out['paper_over_default']:.2f}")
    print(f"JIT: cold compile {jit['cold_compile_s']:.1f} s; a second process with the cache warm adds "
          f"{jit['cached_start_s']:.2f} s and compiles {jit['cached_cache_misses']} functions")
    return 0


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
