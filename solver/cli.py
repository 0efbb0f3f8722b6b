"""Command line: ``python -m solver {run, scenes, keys, show}``.

Exit status: 0 done, 1 the run failed (diverged; what it had is written), 2 bad input
(one-line error, nothing run), 3 the run stopped at its budget (status ``timeout``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports bad arguments in one 'error:' line with exit status 2."""

    def error(self, message: str) -> None:
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    p = OneLineParser(prog="python -m solver", description="Charged cluster-droplet impact simulator.")
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    r = sub.add_parser("run", help="run a scene (a TOML file or a preset name)")
    r.add_argument("scene", help="scene file or preset name (see 'python -m solver scenes')")
    r.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a scene value, e.g. --set field.E=[1000,0,0] --set duration=0.2",
    )
    r.add_argument(
        "--setting",
        action="append",
        default=[],
        metavar="NAME",
        help="apply a named setting before the --set overrides, e.g. --setting paper-literal "
        "(settings: solver/presets/settings)",
    )
    r.add_argument("--out", help="write the run to this HDF5 file (a new file; see --force)")
    r.add_argument(
        "--vtk",
        metavar="FILE",
        help="write the snapshots (output.snapshot_every) and the final state for ParaView: FILE.vtkhdf "
        "(VTKHDF, ParaView 5.12+), FILE.pvd (a .vtp time series) or FILE.vtp (the final state); "
        "checked like --out",
    )
    r.add_argument(
        "--force",
        action="store_true",
        help="replace an existing --out file (never a sweep's results file, a locked file or the "
        "scene file itself)",
    )
    r.add_argument("--json", action="store_true", help="print the result summary as one JSON object")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    sub.add_parser("scenes", help="list the built-in presets")
    sub.add_parser(
        "keys",
        help="list every scene key with its type, default, unit and allowed values",
        description="Every key of a scene file (and of --set), generated from the scene's definitions "
        "(solver/scene/tables.py) and its checks (solver/scene/validate.py).",
    )
    s = sub.add_parser("show", help="summarise a result file")
    s.add_argument("path", help="a run file written by 'python -m solver run --out'")
    return p


def _toml(value) -> str:
    from .scene.toml import _toml_value

    return _toml_value(value)


def _load(source: str, overrides: list[str]):
    """The scene of ``solver run``, with one-line errors that name the file (or preset)."""
    from .health import memory_problem
    from .scene import SceneError, apply_overrides, particle_count, read_scene_dict, scene_from_dict

    path = Path(source)
    try:
        data = read_scene_dict(source)
    except IsADirectoryError:
        raise SceneError(
            f"scene '{source}' is a directory; allowed: a scene file (TOML) or a preset name "
            f"(see 'python -m solver scenes')"
        ) from None
    except UnicodeDecodeError as exc:
        raise SceneError(
            f"scene file '{source}': not UTF-8 text (invalid byte at offset {exc.start}); "
            f"allowed: a TOML scene file"
        ) from None
    except OSError as exc:
        raise SceneError(f"scene file '{source}': cannot read it ({exc.strerror or exc})") from None
    where = f"scene file '{source}'" if path.exists() else f"scene '{source}'"
    if overrides:
        where += " with --set"
    for item in overrides:
        key = item.split("=", 1)[0].strip()
        if "=" not in item or not key or not all(key.split(".")):
            raise SceneError(
                f"--set '{item}': expected key.path=value with a non-empty dotted key, e.g. "
                f"field.E=[1000,0,0]"
            )
    try:
        scene = scene_from_dict(apply_overrides(data, overrides) if overrides else data)
    except SceneError as exc:
        message = str(exc)
        raise SceneError(
            message if message.startswith(("scene file", "--set")) else f"{where}: {message}"
        ) from None
    problem = memory_problem(particle_count(scene))  # before anything is allocated
    if problem:
        raise SceneError(f"{where}: {problem}")
    return scene, where


def _cmd_run(args) -> int:
    import warnings

    from . import io
    from .health import SolverWarning
    from .run import run
    from .scene import SceneError, load_setting

    overrides: dict = {}
    for name in args.setting:
        overrides.update(load_setting(name))
    scene, where = _load(args.scene, [*(f"{k}={_toml(v)}" for k, v in overrides.items()), *args.overrides])
    inputs = (args.scene,) if Path(args.scene).exists() else ()
    if args.out:  # refuse a bad target before computing anything
        problem = io.output_problem(args.out, force=args.force, inputs=inputs)
        if problem:
            raise SceneError(problem)
    if args.vtk:
        problem = _vtk_problem(args.vtk, args.force, inputs, args.out)
        if problem:
            raise SceneError(problem)
    with warnings.catch_warnings():  # printed below as 'warning:' lines, once
        warnings.simplefilter("ignore", SolverWarning)
        try:
            result = run(scene, progress=not args.quiet and not args.json)
        except SceneError as exc:  # found while placing the particles (overlaps, RSA)
            raise SceneError(f"{where}: {exc}") from None
    if args.out:
        # the target may have changed while the run computed (a sweep started on it):
        # never replace a protected file; keep the run under a name of its own instead
        problem = io.output_problem(args.out, force=True, inputs=inputs)
        target = args.out if problem is None else f"{args.out}.{os.getpid()}.h5"
        try:
            io.write_result(result, target)
        except OSError as exc:
            print(
                f"error: could not write the run to '{target}': {' '.join(str(exc).split())}", file=sys.stderr
            )
            return 1
        if problem:
            print(
                f"error: {problem} (it changed while the run computed); the run was written to {target}",
                file=sys.stderr,
            )
            return 2
    if args.vtk:
        code = _write_vtk(result, args.vtk, inputs, args.out)
        if code:
            return code
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        _print_summary(result.to_json())
    for line in result.warnings:
        print(f"warning: {line}", file=sys.stderr)
    if result.status == "failed":
        print(
            f"error: run failed: {result.message}" + (f" (partial result in {args.out})" if args.out else ""),
            file=sys.stderr,
        )
        return 1
    if result.status == "timeout":
        print(f"warning: run stopped: {result.message}", file=sys.stderr)
        return 3
    return 0


def _vtk_problem(path: str, force: bool, inputs: tuple, out: str | None) -> str | None:
    """Why ``--vtk path`` must not be written (one line), or None: what ``--out`` refuses, the
    ``--out`` file itself and a suffix that names no ParaView format."""
    from . import io
    from .vtk import SUFFIXES

    shown = f"--vtk '{path}'"
    if out and Path(path).resolve() == Path(out).resolve():
        return f"{shown} is the --out file; allowed: another file name"
    if Path(path).suffix.lower() not in SUFFIXES and not Path(path).is_dir():
        return f"{shown}: allowed suffixes: .vtkhdf (VTKHDF, ParaView 5.12+), .pvd (a .vtp time series), .vtp"
    problem = io.output_problem(path, force=force, inputs=inputs)
    return problem.replace(f"--out '{Path(path)}'", shown, 1) if problem else None


def _write_vtk(result, path: str, inputs: tuple, out: str | None) -> int:
    """Write the run for ParaView; 0, or the exit status of a failed or redirected write."""
    from . import vtk

    # as with --out: a target that became protected while the run computed is not replaced
    problem = _vtk_problem(path, True, inputs, out)
    target = Path(path)
    if problem:
        target = target.with_name(f"{target.stem}.{os.getpid()}{target.suffix}")
    try:
        vtk.write(target, vtk.frames_from_result(result))
    except (OSError, ValueError) as exc:
        print(f"error: could not write '{target}': {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    if problem:
        print(f"error: {problem} (it changed while the run computed); written to {target}", file=sys.stderr)
        return 2
    return 0


def _print_summary(summary: dict) -> None:
    steps = summary["steps"]
    print(
        f"scene {summary['scene']}: {summary['status']} at t = {summary['t']:.6g} s "
        f"in {summary['wall_time_s']:.2f} s wall"
    )
    print(
        f"  steps: {steps['accepted']} accepted, {steps['rejected']} rejected, "
        f"{steps['iterations_mean']:.2f} iterations per attempt, dt in "
        f"[{steps['dt_min']:.3g}, {steps['dt_max']:.3g}] s"
    )
    for label, key in (("remaining", "fom"), ("deposited", "fom_deposited")):
        f = summary[key]
        print(
            f"  {label} ({f['count']}): deposition fraction {f['deposition_fraction']:.4g} "
            f"(d_tar {f['d_tar']:g}), mean x {f['mean_x']}, var x {f['var_x']}, "
            f"mean d {f['mean_d']}, var d {f['var_d']}, removed {f['removed']}"
        )
    ov = summary["overlap"]
    print(
        f"  overlap: largest pair {ov['run_max_pair_overlap']:.3g}, wall penetration "
        f"{ov['run_max_wall_penetration']:.3g} (radii, over the run)"
    )
    nf = summary.get("near_field") or {}
    if nf.get("method") == "tree":
        final = (
            f"; at the end {nf['final_error_median']:.2g} / {nf['final_error_p99']:.2g}"
            if "final_error_median" in nf
            else ""
        )
        print(
            f"  near field: tree ({nf['chosen_by']}), theta {nf['theta']:.3g}, relative force error "
            f"median {nf['error_median']:.2g}, 99th percentile {nf['error_p99']:.2g} "
            f"({nf['error_sample']} particles against the exact sum{final})"
        )
    elif nf:
        print(f"  near field: direct, all pairs ({nf['chosen_by']})")
    led = summary["ledger"]
    print(
        f"  energy ledger: drift {led['drift']:.3g} J ({led['drift_relative']:.3g} relative), "
        f"dissipated by contacts {led['dissipated']:.4g} J"
    )
    if summary.get("analysis"):
        print(
            "  analysis: "
            + ", ".join(
                f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}"
                for k, v in summary["analysis"].items()
            )
        )
    if summary["message"]:
        print(f"  message: {summary['message']}")


def _cmd_scenes(args) -> int:
    from .scene import load_scene, preset_names

    for name in preset_names():
        scene = load_scene(name)
        print(f"{name:16s} {scene.description}")
    return 0


def _cmd_keys(args) -> int:
    from .scene.keys import format_keys

    try:
        print(format_keys(), flush=True)
    except BrokenPipeError:  # `solver keys | head`: the reader left; not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    return 0


def _cmd_show(args) -> int:
    from .io import read_result

    path = Path(args.path)
    if not path.exists():
        raise FileNotFoundError(f"result file '{path}': no such file")
    try:
        data = read_result(path)
    except (ValueError, KeyError) as exc:
        raise ValueError(f"result file {exc}" if str(exc).startswith("'") else str(exc)) from None
    prov = data["provenance"]
    print(
        f"{path}: scene '{data['scene'].name}', status {data['status']}"
        f"{'' if data['complete'] else ' (incomplete)'}, t = {data['t']:.6g} s"
    )
    print(
        f"  written by solver {prov['package_version']} ({prov['git_commit']}), numpy {prov['numpy']}, "
        f"numba {prov['numba']}, seed {prov['seed']}, on {prov['host']} at {prov['created']}"
    )
    print(
        f"  particles remaining: {data['final']['positions'].shape[0]}, removed: "
        f"{data['final']['removed_ids'].size}, traces: {sorted(data['traces'])}, "
        f"snapshots: {data['snapshots']}"
    )
    _print_summary(data["summary"])
    return 0


def main(argv: list[str] | None = None) -> int:
    from .scene import SceneError

    parser = _parser()
    if not (sys.argv[1:] if argv is None else argv):  # no arguments: the usage, not an error line
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    try:
        commands = {"run": _cmd_run, "scenes": _cmd_scenes, "keys": _cmd_keys, "show": _cmd_show}
        return commands[args.command](args)
    except (SceneError, ValueError, OSError) as exc:
        print("error: " + " ".join(str(exc).split()), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
