"""Command line: ``python -m verify report --out DIR [--quick]`` (and ``render --out DIR``).

Options: ``--only CASE[,CASE...]`` runs those cases only (names: see ``verify.cases.NAMES``),
``--no-studies`` skips the studies, ``--set key.path=value`` (repeatable) applies a solver
setting to every scene of every case (to show that a wrong setting fails the matching case).
``render --out DIR`` redraws the charts and rewrites the pages from ``DIR/results.json``
(no runs). Exit status: 0 when every case passes, 1 when any fails, 2 for bad arguments (one line).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from solver.scene import SceneError, apply_overrides, parse_value


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2
        sys.stderr.write(f"verify: error: {message}\n")
        raise SystemExit(2)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="python -m verify", description="Verification report of the solver (docs/model.md §3, 4, 8, 9)."
    )
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser(
        "report", help="run the cases and studies and write DIR/index.html, report.md, results.json"
    )
    r.add_argument("--out", required=True, type=Path, help="output folder (created if missing)")
    r.add_argument(
        "--quick",
        action="store_true",
        help="the CI-sized report (5-10 minutes on 2 cores, mostly its reference study)",
    )
    from .cases import NAMES

    r.add_argument(
        "--only",
        default="",
        metavar="CASE[,CASE...]",
        help="comma-separated case names (default: all): " + ", ".join(NAMES),
    )
    r.add_argument(
        "--no-studies", action="store_true", help="skip the convergence/stability/work-precision studies"
    )
    r.add_argument(
        "--merge",
        action="store_true",
        help="keep the cases (and with --no-studies the studies) of DIR/results.json not run now",
    )
    r.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="solver setting applied to every case's scenes, e.g. contact.friction_dynamic=0.09",
    )
    g = sub.add_parser("render", help="redraw the charts and rewrite the pages of DIR from DIR/results.json")
    g.add_argument("--out", required=True, type=Path, help="a folder written by 'report'")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from . import cases
    from .report import build, render, summary_lines

    if args.command == "render":
        if not (args.out / "results.json").is_file():
            sys.stderr.write(f"verify: error: no results.json in '{args.out}'\n")
            return 2
        results = render(args.out)
        print("\n".join(summary_lines(results)))
        return 0 if results["summary"]["all_passed"] else 1

    only = [c.strip() for c in args.only.split(",") if c.strip()] or None
    for name in only or []:
        if name not in cases.NAMES:
            sys.stderr.write(f"verify: error: unknown case '{name}'; cases: {', '.join(cases.NAMES)}\n")
            return 2
    overrides = {}
    for item in args.set:
        if "=" not in item:
            sys.stderr.write(f"verify: error: --set '{item}': expected key.path=value\n")
            return 2
        key, text = item.split("=", 1)
        overrides[key.strip()] = parse_value(text.strip())
    if overrides:
        try:
            apply_overrides({}, overrides)
        except SceneError as exc:
            sys.stderr.write(f"verify: error: {exc}\n")
            return 2
    out = args.out
    if out.exists() and not out.is_dir():
        sys.stderr.write(f"verify: error: --out '{out}' exists and is not a folder\n")
        return 2
    if args.merge:
        from .report import _previous

        try:
            _previous(out, args.quick, overrides or None)
        except ValueError as exc:
            sys.stderr.write(f"verify: error: {exc}\n")
            return 2
    t0 = time.perf_counter()
    print(f"verify report -> {out} ({'quick' if args.quick else 'full'})", flush=True)
    results = build(
        out,
        quick=args.quick,
        only=only,
        overrides=overrides or None,
        studies=not args.no_studies,
        log=lambda s: print(s, flush=True),
        merge=args.merge,
    )
    print("\n".join(summary_lines(results)))
    print(
        f"wrote {out / 'index.html'}, {out / 'report.md'}, {out / 'results.json'} in "
        f"{time.perf_counter() - t0:.0f} s"
    )
    return 0 if results["summary"]["all_passed"] else 1
