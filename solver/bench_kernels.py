"""Benchmark of the all-pairs near-field kernel against REBOUND and NumPy.

Run as ``python -m solver.bench_kernels``. Every figure is nanoseconds per ORDERED
pair, i.e. the wall time of one full force evaluation divided by N (N - 1), the
median of ``repeats`` interleaved repeats (implementations alternate inside each
repeat, so slow drifts of the machine hit all of them alike), on ONE thread:

* ``kernel``: :func:`solver.kernels.near_field.near_field_b12` (numba, one thread);
* ``rebound``: REBOUND's C direct summation (``sim.gravity = "basic"``), one gravity
  evaluation through ``reb_simulation_update_acceleration`` (REBOUND 5.2 has no Python
  method for it), the same random positions, unit masses, G = 1;
* ``numpy``: :func:`solver.kernels.near_field.near_field_reference` (N x N x 3
  broadcasting with ``**``); ~1 GB and seconds per call at N = 4000, so it gets fewer
  repeats above ``numpy_full_repeats_max_n`` and is skipped above ``numpy_max_n``.
"""

from __future__ import annotations

import ctypes
import time

import numba
import numpy as np

from .kernels.near_field import near_field_b12, near_field_reference

ALPHA1, BETA1, ALPHA2, BETA2 = 0.5, 1.0, 0.25, 2.0
MIN_SAMPLE_S = 0.02  # fast calls are looped so one timed sample lasts at least this


def _positions(n, seed=12345):
    """N uniform random points in a cube of side 2 N**(1/3) (density ~ 1/8)."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.0, 1.0, size=(n, 3)) * n ** (1.0 / 3.0)


def _calls_per_sample(fn):
    """How many calls make one timed sample of at least MIN_SAMPLE_S."""
    t0 = time.perf_counter()
    fn()
    dt = time.perf_counter() - t0
    return max(1, int(np.ceil(MIN_SAMPLE_S / max(dt, 1e-9))))


def _sample(fn, calls):
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls


def _rebound_setup(pos):
    """A REBOUND simulation with unit masses at pos and a callable that evaluates
    gravity once; also returns the accelerations it produces (for a sanity check)."""
    import rebound

    sim = rebound.Simulation()
    sim.G = 1.0
    sim.gravity = "basic"
    for x, y, z in pos:
        sim.add(m=1.0, x=float(x), y=float(y), z=float(z))
    update = rebound.clibrebound.reb_simulation_update_acceleration
    update.restype = None
    ref = ctypes.byref(sim)

    def evaluate():
        update(ref)

    evaluate()
    acc = np.array([[p.ax, p.ay, p.az] for p in sim.particles])
    return sim, evaluate, acc


def kernel_benchmark(
    sizes=(1000, 4000),
    repeats=7,
    numpy_max_n=4000,
    numpy_full_repeats_max_n=1000,
    numpy_large_repeats=3,
):
    """Median ns per ordered pair of near_field_b12, REBOUND "basic" gravity and NumPy.

    Returns ``{"sizes": {N: {...}}, "kernel_ns_per_pair": ..., "rebound_ns_per_pair":
    ..., "numpy_ns_per_pair": ...}`` (the top-level figures are those of the first
    size, N = 1000 by default) with the ratios ``rebound_over_kernel`` and
    ``numpy_over_kernel`` per size, and notes where NumPy got fewer repeats or none.
    """
    import llvmlite.binding as llvm
    import rebound

    numba.set_num_threads(1)
    result = {
        "unit": "ns per ordered pair, N (N - 1) pairs, median of interleaved repeats, 1 thread",
        "repeats": repeats,
        "cpu": llvm.get_host_cpu_name(),
        "rebound_version": rebound.__version__,
        "sizes": {},
    }
    for n in sizes:
        pos = _positions(n)
        x, y, z = (np.ascontiguousarray(pos[:, k]) for k in range(3))
        fx, fy, fz = np.zeros(n), np.zeros(n), np.zeros(n)
        pairs = n * (n - 1)

        def kernel(x=x, y=y, z=z, fx=fx, fy=fy, fz=fz):
            near_field_b12(x, y, z, ALPHA1, ALPHA2, fx, fy, fz)  # accumulates; harmless

        def numpy_ref(pos=pos):
            return near_field_reference(pos, ALPHA1, BETA1, ALPHA2, BETA2)

        kernel()  # compile (or load from the cache) before timing
        sim, rebound_eval, acc = _rebound_setup(pos)
        # sanity: gravity a_i = sum_j (r_j - r_i)/d^3 is our law with alpha1 = 0, alpha2 = -1
        g = [np.zeros(n), np.zeros(n), np.zeros(n)]
        near_field_b12(x, y, z, 0.0, -1.0, *g)
        g = np.stack(g, axis=1)
        rebound_check = float(np.abs(acc - g).max() / np.abs(g).max())

        entry = {"rebound_vs_kernel_gravity_max_rel_diff": rebound_check}
        impls = {"kernel": kernel, "rebound": rebound_eval}
        numpy_repeats = 0
        if n <= numpy_max_n:
            numpy_repeats = repeats if n <= numpy_full_repeats_max_n else min(repeats, numpy_large_repeats)
            impls["numpy"] = numpy_ref
        calls = {name: _calls_per_sample(fn) for name, fn in impls.items()}
        samples = {name: [] for name in impls}
        for r in range(repeats):
            for name, fn in impls.items():
                if name == "numpy" and r >= numpy_repeats:
                    continue
                samples[name].append(_sample(fn, calls[name]))
        for name, values in samples.items():
            entry[f"{name}_ns_per_pair"] = float(np.median(values)) / pairs * 1e9
            entry[f"{name}_repeats"] = len(values)
        entry["rebound_over_kernel"] = entry["rebound_ns_per_pair"] / entry["kernel_ns_per_pair"]
        if "numpy" in impls:
            entry["numpy_over_kernel"] = entry["numpy_ns_per_pair"] / entry["kernel_ns_per_pair"]
            if numpy_repeats < repeats:
                entry["numpy_note"] = (
                    f"NumPy timed with {numpy_repeats} repeats only (seconds per call, ~1 GB of temporaries)"
                )
        else:
            entry["numpy_ns_per_pair"] = None
            entry["numpy_over_kernel"] = None
            entry["numpy_note"] = f"NumPy skipped for N > {numpy_max_n} (N x N x 3 temporaries)"
        del sim
        result["sizes"][n] = entry
    first = result["sizes"][sizes[0]]
    for key in ("kernel_ns_per_pair", "rebound_ns_per_pair", "numpy_ns_per_pair"):
        result[key] = first[key]
    return result


def _fmt(value, spec):
    return "-" if value is None else format(value, spec)


def main(argv=None):
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    res = kernel_benchmark(sizes=tuple(args.sizes), repeats=args.repeats)
    print(f"near-field pair kernel, {res['unit']}; cpu {res['cpu']}, REBOUND {res['rebound_version']}")
    header = f"{'N':>6} {'kernel':>9} {'REBOUND':>9} {'NumPy':>9} {'REB/kern':>9} {'NumPy/kern':>11}"
    print(header)
    print("-" * len(header))
    for n, e in res["sizes"].items():
        print(
            f"{n:>6} {e['kernel_ns_per_pair']:>9.3f} {e['rebound_ns_per_pair']:>9.3f} "
            f"{_fmt(e['numpy_ns_per_pair'], '>9.1f')} {e['rebound_over_kernel']:>9.1f} "
            f"{_fmt(e['numpy_over_kernel'], '>11.0f')}"
        )
    for n, e in res["sizes"].items():
        if "numpy_note" in e:
            print(f"N = {n}: {e['numpy_note']}")
        diff = e["rebound_vs_kernel_gravity_max_rel_diff"]
        print(f"N = {n}: REBOUND vs kernel gravity, max rel diff {diff:.1e}")
    return res


if __name__ == "__main__":
    main()
