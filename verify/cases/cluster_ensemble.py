"""docs/model.md §10: cluster-impact ensembles against the converged soft-contact reference.

The reference scene is chaotic and the impulse model's figures move with the step, so
ensembles (8 seeds) are compared with a soft-contact reference converged in its sub-step
and its stiffness (``verify.studies.reference``, which holds the criterion). Rows per
field (quick: 100 particles, 0.2 s, E = 1000 and 10^4; full: the reference scene at every
field of the paper's sweep and the B case):

* the reference converged: its ensemble against the same stiffness at half the sub-step
  and against 4x the stiffness at half the sub-step, score <= 1 (1 % or 2 combined SE);
* the preset's default setting accurate: score <= 1 against the reference (2 % or 2 SE);
* every other setting's score and CPU cost, as information (the work-precision chart):
  the paper-literal scheme, the impulse model with and without its step limits and at
  dt_max/4 and /16, soft contacts at softer stiffnesses.
"""

from __future__ import annotations

from pathlib import Path

from ..common import CaseResult, row
from ..studies import reference as ref

WHY_CONVERGED = (
    "docs/model.md §10: the reference agrees with half the sub-step and with 4x the stiffness within "
    "max(2 combined SE, 1 %, floors 0.01 / 0.002 m); score <= 1"
)
WHY_ACCURATE = (
    "docs/model.md §10: a setting is accurate when its means agree with the reference within "
    "max(2 combined SE, 2 %, floors 0.01 / 0.002 m) at every field; score <= 1"
)

#: the study of the last run (the report draws its chart from it)
LAST: dict = {}


#: the stored full-size ensembles (reused where the scene hash and the code version match)
STORED = Path(__file__).resolve().parents[2] / "docs" / "verification" / "ensembles"


def run(quick: bool = True, overrides: dict | None = None, cache: Path | None = None) -> CaseResult:
    """The quick study computes everything in the run; the full one reads and writes
    ``cache``, by default the repository's stored ensembles (:data:`STORED`)."""
    cr = CaseResult("cluster_ensemble", "cluster-impact: every setting against the soft reference", "10")
    if cache is None and not quick:
        cache = STORED
    out = ref.study(quick, cache=cache, log=lambda m: None)
    LAST.clear()
    LAST.update(out)
    for f in out["fields"]:
        label = f"E={f['E']:g}" + (f", B={f['B']:g}" if f["B"] else "")
        r = f["reference"]
        # the convergence pair is run where the stiffness is searched (ref.CONVERGENCE_FIELDS)
        last = r["tried"][-1] if r["tried"] else None
        pair = (("substep_halved", "half the sub-step"), ("stiffness_4x", "4x the stiffness"))
        for key, what in pair if last else ():
            cr.rows.append(
                row(
                    f"cluster-impact {label}: soft reference (max_overlap {r['max_overlap']:g}) "
                    f"agrees with {what}",
                    0.0,
                    last[key]["score"],
                    1.0,
                    kind="bound",
                    section="10",
                    justification=WHY_CONVERGED,
                    notes=f"worst figure: {last[key]['worst']}; stiffnesses tried (max_overlap): "
                    + ", ".join(f"{t['max_overlap']:g}" for t in r["tried"]),
                )
            )
        default = f["settings"]["preset default"]
        cr.rows.append(
            row(
                f"cluster-impact {label}: the preset's default setting is accurate (score)",
                0.0,
                default["score"],
                1.0,
                kind="bound",
                section="10",
                justification=WHY_ACCURATE,
                notes=f"worst figure: {default['worst']}; {default['cpu_seconds_per_run']:.2f} CPU s per run",
            )
        )
    cr.data["study"] = out
    cheapest = out["cheapest_accurate"]
    cr.notes.append(
        f"cheapest setting accurate at every field: {ref.cheapest_label(cheapest)}"
        f" ({cheapest['cpu_seconds_per_run_summed'] or float('nan'):.2f} CPU s per run, "
        "summed over the fields)"
    )
    for f in out["fields"]:
        scores = ", ".join(
            f"{k} {v['score']:.2f} ({v['cpu_seconds_per_run']:.2f} s)" for k, v in f["settings"].items()
        )
        cr.notes.append(f"E={f['E']:g} B={f['B']:g}: score (CPU s/run): {scores}")
    for f in out["fields"]:
        for t in f["reference"]["tried"]:
            cr.notes.append(
                f"convergence at E={f['E']:g} B={f['B']:g}, max_overlap {t['max_overlap']:g}: "
                f"sub-step halved "
                f"{t['substep_halved']['score']:.2f} ({t['substep_halved']['worst']}), stiffness x4 "
                f"{t['stiffness_4x']['score']:.2f} ({t['stiffness_4x']['worst']})"
                + (" - converged" if t["converged"] else "")
            )
    for f in out["fields"]:
        cr.notes.append(
            f"E={f['E']:g} B={f['B']:g}: reference ensemble {provenance_line(f['reference_ensemble'])}"
        )
    return cr


def provenance_line(ens: dict) -> str:
    """Where a stored ensemble came from: reused or computed now, its code and its run."""
    prov = ens.get("provenance", {})
    how = "reused from the cache" if ens.get("reused") else "computed in this run"
    return (
        f"{ens.get('key', '?')}: {how}; {ens.get('completed', '?')} runs done; made by solver "
        f"{prov.get('package_version', '?')} at commit {str(prov.get('git_commit', '?'))[:10]} "
        f"(sources {ens.get('source_fingerprint', '?')}, golden record {ens.get('golden_record', '-')}) "
        f"on {prov.get('host', '?')} at {prov.get('created', '?')}"
    )
