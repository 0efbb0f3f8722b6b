"""``python -m sweep {run, table, plot, export, submit}``.

Exit status of ``run``: 0 every point done, 1 some points failed or timed out, 2 refused
(bad sweep file or arguments, mis-launch, results file locked or of another sweep),
3 checkpointed (stopped by SIGTERM/SIGUSR1; run the same command again to resume).
"""

from __future__ import annotations

import argparse
import math
import sys

from solver.cli import OneLineParser


def _parser() -> argparse.ArgumentParser:
    from solver import __version__

    p = OneLineParser(prog="python -m sweep", description="MPI parameter sweeps of the droplet solver.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    r = sub.add_parser("run", help="run or resume a sweep (mpiexec -n N python -m sweep run SWEEP --out F)")
    r.add_argument("sweep", help="the sweep file (TOML)")
    r.add_argument("--out", required=True, help="the results file (HDF5); an existing one is resumed")
    r.add_argument(
        "--force",
        action="store_true",
        help="resume even if the file was written for another definition or solver version",
    )
    r.add_argument("--retry-failed", action="store_true", help="run failed and timed-out points again")
    r.add_argument("--threads", type=int, default=1, help="numba threads per rank (default 1)")
    r.add_argument(
        "--grace",
        type=float,
        default=60.0,
        help="seconds in-flight points may take after SIGTERM/SIGUSR1 (default 60)",
    )
    r.add_argument(
        "--flush-interval",
        type=float,
        default=None,
        metavar="SECONDS",
        help="write and flush results at most this often (default: every row up to 64 "
        "ranks, every second above)",
    )
    r.add_argument("--quiet", action="store_true", help="no progress lines")
    r.add_argument(
        "--progress-every",
        type=float,
        default=5.0,
        metavar="SECONDS",
        help="off a terminal (mpiexec, srun, a log): a progress line at most this often while "
        "points finish (default 5; every 30 s or this while none does)",
    )
    t = sub.add_parser(
        "table",
        help="print the results table (one row per grid point, mean ± SE)",
        description="The results of a sweep. Default: one row per grid point with the swept "
        "parameters and a few figures of merit as mean ± standard error over the "
        "replicas, with units, fitted to 100 columns.",
    )
    t.add_argument("results", help="the results file (HDF5) of `sweep run`; readable while the sweep runs")
    t.add_argument(
        "--columns",
        default=None,
        metavar="NAMES",
        help="comma-separated figure columns instead of the default ones: dep_fraction, "
        "thickness, dep_thickness, removed_fraction, any fom_* or dep_* figure "
        "(e.g. fom_mean_x, dep_std_d) or any numeric column of --all",
    )
    t.add_argument(
        "--replicas", action="store_true", help="one row per replica (point) instead of per grid point"
    )
    t.add_argument("--all", action="store_true", help="every stored column, one row per replica (wide)")
    t.add_argument(
        "--csv",
        action="store_true",
        help="CSV on stdout, of the same view (per grid point: <figure>_mean and <figure>_se)",
    )
    pl = sub.add_parser("plot", help="charts of the figures of merit and deposit pictures (PNG)")
    pl.add_argument("results", help="the results file (HDF5) of `sweep run`; readable while the sweep runs")
    pl.add_argument("--out", required=True, help="folder for the PNG files")
    pl.add_argument(
        "--points",
        nargs="*",
        default=None,
        help="point ids (or indices) whose deposits to draw (default: a few)",
    )
    ex = sub.add_parser(
        "export",
        help="particles for ParaView (VTKHDF, or a .pvd/.vtp time series)",
        description="Write the final state of a sweep point, or the snapshots and final "
        "state of a solver run file, for ParaView: FILE.vtkhdf (VTKHDF, one "
        "file, ParaView 5.12+), FILE.pvd (a .vtp per time step in FILE_vtp/) or "
        "FILE.vtp (the final state).",
    )
    ex.add_argument("results", help="a sweep results file (HDF5) or a `solver run --out` file")
    ex.add_argument(
        "point",
        nargs="?",
        default=None,
        help="the point id or index (`sweep table --replicas`); only for a sweep file",
    )
    ex.add_argument("--out", required=True, help="the output file: .vtkhdf, .pvd or .vtp")
    ex.add_argument(
        "--rerun",
        action="store_true",
        help="compute the sweep point again for velocities, particle ids and snapshots (the "
        "results file keeps final positions only)",
    )
    ex.add_argument(
        "--snapshot-every",
        type=int,
        default=0,
        metavar="STEPS",
        help="with --rerun: a snapshot every STEPS accepted steps (default: the final state)",
    )
    su = sub.add_parser("submit", help="render a Slurm batch script for a sweep and sbatch it")
    su.add_argument("sweep", help="the sweep file (TOML)")
    su.add_argument("--out", required=True, help="the results file (HDF5)")
    su.add_argument("--nodes", type=int, default=1, help="Slurm nodes (default 1)")
    su.add_argument(
        "--ntasks-per-node", type=int, default=2, help="MPI ranks per node, one per core (default 2)"
    )
    su.add_argument("--time", default="01:00:00", help="time limit HH:MM:SS (or D-HH:MM:SS)")
    su.add_argument("--partition", default=None, help="Slurm partition (default: the cluster's default)")
    su.add_argument("--account", default=None, help="Slurm account to charge (default: the user's default)")
    su.add_argument("--job-name", default=None, help="Slurm job name (default: sweep-<the sweep's name>)")
    su.add_argument(
        "--requeue",
        action="store_true",
        help="checkpoint before the time limit and requeue until the sweep is complete",
    )
    su.add_argument(
        "--python", default=None, help="the interpreter the job runs (default: the one running this command)"
    )
    su.add_argument("--dry-run", action="store_true", help="print the script, do not submit")
    return p


def _seconds(option: str, value: float, low: float, low_open: bool = False, high: float = 86400.0) -> None:
    """Refuse NaN, infinite and out-of-range durations (a NaN flush interval would never flush)."""
    from .grid import SweepError

    if not (math.isfinite(value) and (value > low if low_open else value >= low) and value <= high):
        bound = f"> {low:g}" if low_open else f">= {low:g}"
        raise SweepError(f"{option} {value}: allowed: a finite number of seconds {bound} and <= {high:g}")


def main(argv: list[str] | None = None) -> int:
    from .grid import SweepError

    parser = _parser()
    if not (sys.argv[1:] if argv is None else argv):  # no arguments: the usage, not an error line
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        if args.command == "run":
            if args.threads < 1:
                raise SweepError(f"--threads {args.threads}: allowed: >= 1")
            _seconds("--grace", args.grace, 0.0)
            if args.flush_interval is not None:
                _seconds("--flush-interval", args.flush_interval, 0.0)
            _seconds("--progress-every", args.progress_every, 0.0, low_open=True)
            from .mpi import run_sweep

            return run_sweep(
                args.sweep,
                args.out,
                force=args.force,
                retry_failed=args.retry_failed,
                threads=args.threads,
                progress=not args.quiet,
                grace=args.grace,
                flush_interval=args.flush_interval,
                progress_every=args.progress_every,
            )
        if args.command == "table":
            return _table(args)
        if args.command == "plot":
            from .plot import plot_results

            for path in plot_results(args.results, args.out, args.points):
                print(path)
            return 0
        if args.command == "export":
            from .paraview import export

            if args.snapshot_every < 0 or (args.snapshot_every and not args.rerun):
                raise SweepError(f"--snapshot-every {args.snapshot_every}: allowed: >= 0, with --rerun")
            for path in export(
                args.results,
                args.out,
                args.point,
                rerun=args.rerun,
                snapshot_every=args.snapshot_every,
                log=lambda m: print(m, file=sys.stderr),
            ):
                print(path)
            return 0
        if args.command == "submit":
            from .submit import submit

            return submit(args)
    except SweepError as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C before the sweep installed its own handler
        print("error: interrupted", file=sys.stderr)
        return 130
    return 2


def _table(args) -> int:
    from .table import emit, table

    columns = [c.strip() for c in args.columns.split(",") if c.strip()] if args.columns else None
    emit(table(args.results, csv=args.csv, every=args.all, replicas=args.replicas, columns=columns))
    return 0
