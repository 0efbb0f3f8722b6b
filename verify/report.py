"""The verification report: run the cases and studies, write JSON, Markdown and HTML.

``build(out, quick)`` runs every case of ``verify.cases`` and every study of
``verify.studies``, draws the charts (``verify.plots``) and writes

* ``results.json``: ``cases`` (every checked row: name, expected, measured, error,
  tolerance, passed, verdict, justification, section, REBOUND value where there is
  one), ``groups`` (per case: title, notes, raw data, seconds), ``studies`` (all the
  studies' numbers: observed orders, stability limits, work-precision points),
  ``charts`` and ``summary``;
* ``report.md`` and ``index.html`` (self-contained apart from the PNGs beside it,
  readable offline): the same tables, each chart with its axes, units and a one-line
  reading.
"""

from __future__ import annotations

import html
import json
import math
import platform
import textwrap
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

import solver

from . import cases as case_registry
from . import plots
from .common import CaseResult, plain, row
from .studies import convergence, stability, work_precision
from .studies import reference as reference_study

CASE_CHARTS = {
    "sliding": plots.sliding,
    "spring_pair": plots.spring_pair,
    "collisions": plots.restitution,
    "wall_impact": plots.wall_impact,
    "ledger": plots.ledger,
    "cluster_rebound": plots.cluster_rebound,
    "cluster_ensemble": reference_study.case_chart,
}


def _run_case(name: str, quick: bool, overrides: dict | None) -> CaseResult:
    t0 = time.perf_counter()
    module = case_registry.get(name)
    try:
        cr = module.run(quick=quick, overrides=overrides)
    except Exception as exc:  # a crashed case is a failed case, and the report goes on
        cr = CaseResult(name, name, "-")
        cr.rows.append(
            row(
                f"{name}: case ran to the end",
                "no exception",
                f"{type(exc).__name__}: {exc}",
                0.0,
                kind="match",
                justification="a case that crashes has failed",
                section="-",
                notes=traceback.format_exc(limit=3),
            )
        )
    cr.seconds = time.perf_counter() - t0
    return cr


def build(
    out: Path,
    quick: bool = True,
    only: list[str] | None = None,
    overrides: dict | None = None,
    studies: bool = True,
    log=print,
    merge: bool = False,
) -> dict:
    """Run everything, write the report into ``out``; returns the results dict.

    ``merge``: keep what ``out/results.json`` holds of the cases (and, without
    ``studies``, the studies) not run now, so that one case of a long report can be run
    again, or run last (the full study's stored ensembles), into the same report."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    previous = _previous(out, quick, overrides) if merge else None
    t_start = time.perf_counter()
    warnings.filterwarnings("ignore", category=RuntimeWarning, module="numpy")
    groups: list[CaseResult] = []
    for name in only or case_registry.NAMES:
        cr = _run_case(name, quick, overrides)
        groups.append(cr)
        failed = sum(not r["passed"] for r in cr.rows)
        log(f"  case {name:17s} {len(cr.rows):3d} rows, {failed:2d} failed  ({cr.seconds:6.1f} s)")
    results_studies = {}
    if studies:
        for name, module in (
            ("convergence", convergence),
            ("stability", stability),
            ("work_precision", work_precision),
        ):
            t0 = time.perf_counter()
            results_studies[name] = module.run(quick)
            results_studies[name]["seconds"] = time.perf_counter() - t0
            log(f"  study {name:16s} ({results_studies[name]['seconds']:6.1f} s)")
    for cr in groups:
        for r in cr.rows:
            r["case"] = cr.name
    run_now = {cr.name for cr in groups}
    rows = [r for cr in groups for r in cr.rows]
    kept_groups, merged, kept_seconds = [], [], 0.0
    if previous is not None:
        kept_groups = [g for g in previous["groups"] if g["name"] not in run_now]
        rows = [r for r in previous["cases"] if r.get("case") not in run_now] + rows
        kept_seconds = sum(g.get("seconds", 0.0) for g in kept_groups)
        if not studies:
            results_studies = previous.get("studies", {})
            kept_seconds += sum(v.get("seconds", 0.0) for v in results_studies.values())
        merged = previous["meta"].get("merged", []) + [
            {"date": previous["meta"]["date"], "kept": [g["name"] for g in kept_groups]}
        ]
        rows.sort(key=lambda r: _case_rank(r.get("case")))
    summary = {
        "rows": len(rows),
        "passed": sum(r["passed"] for r in rows),
        "failed": sum(not r["passed"] for r in rows),
        "expected_limitations": sum(r["verdict"] == "expected limitation" for r in rows),
        "all_passed": all(r["passed"] for r in rows),
        # with --merge: this run's time and the kept cases' (and studies') own
        "seconds": time.perf_counter() - t_start + kept_seconds,
    }
    results = plain(
        {
            "meta": {
                "quick": quick,
                "overrides": overrides or {},
                "solver_version": solver.__version__,
                "python": platform.python_version(),
                "numpy": np.__version__,
                "machine": platform.machine(),
                "date": time.strftime("%Y-%m-%d %H:%M:%S"),
                "merged": merged,
            },
            "summary": summary,
            "cases": rows,
            "groups": _ordered(
                kept_groups
                + [
                    {
                        "name": cr.name,
                        "title": cr.title,
                        "section": cr.section,
                        "seconds": cr.seconds,
                        "notes": cr.notes,
                        "passed": cr.passed,
                        "data": cr.data,
                    }
                    for cr in groups
                ]
            ),
            "studies": results_studies,
            "charts": [],
        }
    )
    results["charts"] = draw_charts(results, out, log)
    write(results, out)
    return results


def _previous(out: Path, quick: bool, overrides: dict | None) -> dict | None:
    """The report in ``out`` to merge into: None when there is none; a ValueError when it
    was made with another size or other settings (its rows would not be comparable)."""
    path = out / "results.json"
    if not path.is_file():
        return None
    previous = json.loads(path.read_text())
    meta = previous.get("meta", {})
    if meta.get("quick") != quick or (meta.get("overrides") or {}) != (overrides or {}):
        raise ValueError(
            f"--merge: {path} was made with quick={meta.get('quick')} and --set "
            f"{meta.get('overrides') or {}}; this run has quick={quick} and --set {overrides or {}}"
        )
    return previous


def _case_rank(name: str | None) -> int:
    """A case's place in the report's order (unknown names last)."""
    order = case_registry.NAMES
    return order.index(name) if name in order else len(order)


def _ordered(groups: list[dict]) -> list[dict]:
    return sorted(groups, key=lambda g: _case_rank(g["name"]))


def draw_charts(results: dict, out: Path, log=print) -> list[dict]:
    """Draw every chart from the (JSON-ready) results into ``out``; returns their entries."""
    charts = []
    for g in results["groups"]:
        fn = CASE_CHARTS.get(g["name"])
        if fn is not None and g["data"]:
            try:
                charts.append({**fn({"data": g["data"]}, out), "case": g["name"]})
            except Exception as exc:  # pragma: no cover - a chart must not sink the report
                log(f"  chart for {g['name']} failed: {type(exc).__name__}: {exc}")
    st = results["studies"]
    if "convergence" in st:
        charts.append({**plots.convergence(st["convergence"], out), "study": "convergence"})
    if "stability" in st:
        charts.append({**plots.stability(st["stability"], out), "study": "stability"})
    if "work_precision" in st:
        wp = st["work_precision"]
        for key in ("gyration", "spring_pair"):
            charts.append({**plots.wp_smooth(wp, key, out), "study": "work_precision"})
        if "cluster" in wp:
            charts.append({**plots.wp_cluster(wp, out), "study": "work_precision"})
    return charts


def write(results: dict, out: Path) -> None:
    (out / "results.json").write_text(json.dumps(results, indent=1, allow_nan=False))
    (out / "report.md").write_text(markdown(results))
    (out / "index.html").write_text(to_html(results))


def render(out: Path) -> dict:
    """Redraw the charts and rewrite report.md and index.html from ``out/results.json``."""
    out = Path(out)
    results = json.loads((out / "results.json").read_text())
    results["charts"] = draw_charts(results, out)
    write(results, out)
    return results


# ---------------------------------------------------------------- text


def fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v == 0.0:
            return "0"
        a = abs(v)
        return f"{v:.4g}" if 1e-3 <= a < 1e5 else f"{v:.3e}"
    if isinstance(v, list):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


#: the printed summary (and the report's summary block) wraps at this width
SUMMARY_WIDTH = 100


def summary_lines(results: dict) -> list[str]:
    s = results["summary"]
    lines = [
        f"verification report ({'quick' if results['meta']['quick'] else 'full'}): {s['passed']}/{s['rows']} "
        f"rows passed, {s['failed']} failed, {s['expected_limitations']} expected limitations, "
        f"{s['seconds']:.0f} s"
    ]
    failed = [r for r in results["cases"] if not r["passed"]]
    for r in failed[:14]:
        lines.append(
            f"  FAILED {r['name']}: measured {fmt(r['measured'])}, error {fmt(r['error'])} > "
            f"tolerance {fmt(r['tolerance'])}"
        )
    if len(failed) > 14:
        lines.append(f"  ... and {len(failed) - 14} more failed rows (see report.md)")
    st = results.get("studies", {})
    if "convergence" in st:
        for key in ("smooth", "collisions"):
            d = st["convergence"][key]["methods"]
            lines.append(
                f"  order ({key}): " + ", ".join(f"{k} {fmt(m['order']['fit'])}" for k, m in d.items())
            )
    if "stability" in st:
        for problem, prob in st["stability"]["problems"].items():
            bits = []
            for label, m in prob["methods"].items():
                if m["applies"]:
                    lim = m["largest_stable"]
                    bits.append(f"{label} {'all' if lim is None else fmt(lim)}")
            lines.append(f"  largest stable x ({problem}): " + ", ".join(bits))
    if "work_precision" in st:
        for c in st["work_precision"]["conclusions"]:
            lines.append("  " + c)
    return wrap_lines(lines)


def wrap_lines(lines: list[str], width: int = SUMMARY_WIDTH) -> list[str]:
    """Long lines wrapped at ``width`` columns, continuations indented under their first
    word (words and numbers are never split)."""
    out = []
    for line in lines:
        if len(line) <= width:
            out.append(line)
            continue
        indent = line[: len(line) - len(line.lstrip())]
        out += textwrap.wrap(
            line,
            width,
            initial_indent="",
            subsequent_indent=indent + "    ",
            break_long_words=False,
            break_on_hyphens=False,
        ) or [line]
    return out


def cell(v) -> str:
    """A Markdown table cell: the formatted value with its pipes escaped."""
    return fmt(v).replace("|", "\\|")


def _case_table_md(rows: list[dict]) -> list[str]:
    out = [
        "| check | expected | measured | error | tolerance | REBOUND | verdict | why this tolerance |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        verdict = r["verdict"].upper() if not r["passed"] else r["verdict"]
        out.append(
            f"| {cell(r['name'])} | {cell(r['expected'])} | {cell(r['measured'])} | {cell(r['error'])} | "
            f"{cell(r['tolerance'])} | {cell(r.get('rebound'))} | {verdict} | {cell(r['justification'])} |"
        )
    return out


def markdown(results: dict) -> str:
    L = ["# Verification report", ""]
    L += ["```", *summary_lines(results), "```", ""]
    m = results["meta"]
    L.append(
        f"Solver {m['solver_version']}, Python {m['python']}, NumPy {m['numpy']}, {m['machine']}, "
        f"{m['date']}; {'--quick' if m['quick'] else 'full'} run."
        + "".join(
            f" Merged (`--merge`): {', '.join(x['kept'])} kept from the run of {x['date']}."
            for x in m.get("merged", [])
            if x["kept"]
        )
    )
    L.append("")
    L.append(
        "Each row is one checked quantity of a scene run through the solver's real code paths: the exact or "
        "reference value, the measured one, the error (relative unless the tolerance is a bound), the "
        "tolerance and why it is what it is, and REBOUND's value of the same quantity where it integrates "
        "the problem too. A row marked 'expected limitation' failed at the default settings for a known "
        "reason (the step does not resolve the physics), the run said so (coarse-step warning), and it "
        "passes at the step the warning recommends; it counts as passed only if all three hold. "
        "Regenerate with `python -m verify report --out DIR` (add `--quick` for the CI-sized run)."
    )
    L.append("")
    charts_by_case = {c.get("case"): c for c in results["charts"] if c.get("case")}
    for g in results["groups"]:
        rows = [r for r in results["cases"] if r.get("case") == g["name"]]
        where = f" (docs/model.md §{g['section']})" if g["section"] not in ("", "-") else ""
        L += [f"## {g['title']}{where}", ""]
        L += _case_table_md(rows)
        L.append("")
        for n in g["notes"]:
            L.append(f"- {n}")
        for r in rows:
            if r.get("notes"):
                L.append(f"- *{r['name']}*: {r['notes']}")
        ch = charts_by_case.get(g["name"])
        if ch:
            L += ["", f"![{ch['title']}]({ch['file']})", "", f"*{ch['reading']}*"]
        L.append("")
    st = results.get("studies", {})
    if st:
        L += _studies_md(st, results["charts"])
    return "\n".join(L) + "\n"


def _studies_md(st: dict, charts: list[dict]) -> list[str]:
    L = ["## Studies", ""]
    if "convergence" in st:
        c = st["convergence"]
        L += [
            "### Convergence: observed order with fixed steps iterated to round-off",
            "",
            "| scene | method | expected | observed (fit) | pairwise | errors (m) |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for key in ("smooth", "collisions"):
            for label, m in c[key]["methods"].items():
                L.append(
                    f"| {key} | {label} | {fmt(m['expected'])} | {fmt(m['order']['fit'])} | "
                    f"{fmt(m['order']['pairwise'])} | {fmt(m['error'])} |"
                )
        L.append("")
        for key in ("smooth", "collisions"):
            for tag, ref in c[key]["references"].items():
                L.append(
                    f"- {key} reference ({tag}, dt = {fmt(ref['dt'])} s): one more halving moves it by "
                    f"{fmt(ref['halving_difference'])} m against a smallest error of "
                    f"{fmt(ref['smallest_error'])} m: "
                    f"{'confirmed' if ref['confirmed'] else 'NOT confirmed'}."
                )
        for label, m in c["collisions"]["methods"].items():
            L.append(f"- collisions, {label}: self-convergence order {fmt(m['self_order']['fit'])}.")
        L += _chart_md(charts, "convergence")
    if "stability" in st:
        s = st["stability"]
        L += [
            "### Stability against stiffness",
            "",
            "| problem | method | largest stable x | fixed point fails from x | iteration limit (theory) | "
            "explicit limit (theory) |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for problem, prob in s["problems"].items():
            for label, m in prob["methods"].items():
                if not m["applies"]:
                    L.append(f"| {problem} | {label} | n/a ({m['why']}) | | | |")
                    continue
                lim = "stable on the whole grid" if m["largest_stable"] is None else fmt(m["largest_stable"])
                L.append(
                    f"| {problem} | {label} | {lim} | {fmt(m.get('first_iteration_failure'))} | "
                    f"{fmt(m.get('iteration_limit_theory'))} | {fmt(m.get('blow_up_theory'))} |"
                )
        L.append("")
        L.append("Adaptive phi-rule with dt_max beyond the iteration limit (x_max = rate * dt_max):")
        L.append("")
        L.append("| problem | x_max | status | accepted | rejected | median x | relative energy drift |")
        L.append("| --- | --- | --- | --- | --- | --- | --- |")
        for problem, prob in s["problems"].items():
            for a in prob["adaptive"]:
                L.append(
                    f"| {problem} | {fmt(a['x_max'])} | {a['status']} | {a['accepted']} | {a['rejected']} | "
                    f"{fmt(a['x_median'])} | {fmt(a['energy_drift_relative'])} |"
                )
        L.append("")
        for k, v in s["default_penalty"].items():
            L.append(
                f"- Default penalty (K = 1e8, beta = 2) carrying a load alone at {k}: rest penetration "
                f"{fmt(v['rest_penetration_radii'])} radii, stiffness {fmt(v['effective_stiffness'])} N/m, "
                f"W dt_max = {fmt(v['W_dt_max'])}."
            )
        L += _chart_md(charts, "stability")
    if "work_precision" in st:
        w = st["work_precision"]
        L += ["### Speed against accuracy", ""]
        for c in w["conclusions"]:
            L.append(f"- {c}")
        if "cluster" in w:
            L += [
                "",
                "| E (N/C) | setting | score | worst figure | mean time per run (s) | runs completed |",
                "| --- | --- | --- | --- | --- | --- |",
            ]
        for E, entries in w.get("cluster", {"fields": {}})["fields"].items():
            for label, e in entries.items():
                sc = e.get("score")
                L.append(
                    f"| {E} | {label} | {fmt(sc['score']) if sc else 'reference'} | "
                    f"{sc['worst'] if sc else '-'} | {fmt(e['seconds_mean'])} | "
                    f"{e['completed']}/{len(e['seeds'])} |"
                )
        L.append("")
        ch = w["chain"]
        ev = ch["event_driven"]
        L.append(
            "- Why no step-converged cluster reference: three spheres 0.025 m apart hitting the wall at "
            "50 m/s "
            f"need {ev['events']} binary collisions in the event-driven solution, the closest "
            f"{fmt(ev['min_interval'])} s apart; final speeds {fmt(ev['velocities'])} m/s. The solver at "
            + "; ".join(f"dt = {fmt(r['dt'])} s: {fmt(r['velocities'])}" for r in ch["solver"])
            + "."
        )
        L += _chart_md(charts, "work_precision")
    return L


def _chart_md(charts, study) -> list[str]:
    L = []
    for ch in charts:
        if ch.get("study") == study:
            L += ["", f"![{ch['title']}]({ch['file']})", "", f"*{ch['title']}.* {ch['reading']}"]
    return L + [""]


# ---------------------------------------------------------------- HTML

CSS = """
body{font-family:sans-serif;max-width:1200px;margin:1em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:.5em 0 1em;font-size:13px}
td,th{border:1px solid #bbb;padding:3px 6px;vertical-align:top}
th{background:#eee}
td.num{text-align:right;font-family:monospace}
tr.failed td{background:#fdd} tr.limitation td{background:#ffe9b3}
.just{font-size:11px;color:#555}
img{max-width:100%;border:1px solid #ddd}
pre{background:#f6f6f6;padding:.5em;overflow-x:auto;font-size:12px}
p.reading{font-style:italic}
"""


def to_html(results: dict) -> str:
    """The report as one HTML page (tables inline, the PNG charts beside it)."""
    md = markdown(results)
    body = []
    in_table = False
    in_pre = False
    small_last = False
    for line in md.splitlines():
        if line.startswith("```"):
            body.append("</pre>" if in_pre else "<pre>")
            in_pre = not in_pre
            continue
        if in_pre:
            body.append(html.escape(line))
            continue
        if line.startswith("|"):
            cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
            if set(line.replace("|", "").strip()) <= {"-", " "}:
                continue
            if not in_table:
                body.append("<table>")
                body.append("<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in cells) + "</tr>")
                in_table = True
                small_last = cells[-1] == "why this tolerance"
                continue
            cls = ""
            if "FAILED" in cells:
                cls = ' class="failed"'
            elif "expected limitation" in cells:
                cls = ' class="limitation"'
            cells = [c.replace("\\|", "|") for c in cells]
            tds = [
                f'<td class="num">{html.escape(c)}</td>' if _numeric(c) else f"<td>{html.escape(c)}</td>"
                for c in cells
            ]
            if small_last and tds:
                tds[-1] = f'<td class="just">{html.escape(cells[-1])}</td>'
            body.append(f"<tr{cls}>" + "".join(tds) + "</tr>")
            continue
        if in_table:
            body.append("</table>")
            in_table = False
        if line.startswith("### "):
            body.append(f"<h3>{html.escape(line[4:])}</h3>")
        elif line.startswith("## "):
            body.append(f"<h2>{html.escape(line[3:])}</h2>")
        elif line.startswith("# "):
            body.append(f"<h1>{html.escape(line[2:])}</h1>")
        elif line.startswith("!["):
            alt, src = line[2:].split("](", 1)
            body.append(f'<p><img src="{html.escape(src.rstrip(")"))}" alt="{html.escape(alt)}"></p>')
        elif line.startswith("- "):
            body.append(f"<p>&bull; {html.escape(line[2:]).replace('*', '')}</p>")
        elif line.startswith("*") and line.endswith("*") or line.startswith("*"):
            body.append(f'<p class="reading">{html.escape(line.replace("*", ""))}</p>')
        elif line.startswith("Tolerances:"):
            body.append(f'<p class="just">{html.escape(line)}</p>')
        elif line.strip():
            body.append(f"<p>{html.escape(line)}</p>")
    if in_table:
        body.append("</table>")
    return (
        '<!DOCTYPE html>\n<html><head><meta charset="utf-8"><title>Verification report</title>'
        f"<style>{CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )


def _numeric(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False
