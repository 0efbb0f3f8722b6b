"""docs/model.md §7 and 4: the default setting against a reference ensemble on cluster-impact.

The reference scene is chaotic, so single runs are not compared: ensembles of 8 seeds
(RSA packings) are, on the figures of merit of docs/model.md §6 (deposition fraction, mean x,
var x, mean d, std d; ``verify.studies.work_precision``). The reference is the adaptive
phi-rule at dt_max/16 with TOL 1e-10 (docs/model.md §4: "a reference run for accuracy studies
shrinks Dt_max (e.g. by 16, confirmed by halving once more) and sets TOL to 1e-10").

Rows, at E = 1000 and 10^4 N/C (N = 100 and 0.2 s in --quick, the full scene in full):
the default setting's score (max over figures of |mean - mean_ref| / max(2 combined
standard errors, floor)) must be <= 1 (the issue's acceptance test), and so must the
dt_max/32 ensemble's against the reference (else the reference itself is not converged
and no setting can be judged against it).
"""

from __future__ import annotations

from ..common import CaseResult, row
from ..studies import work_precision as wp

WHY = (
    "issue: mean figures within two combined standard errors of the reference's "
    "(absolute floors for figures near zero); score <= 1"
)


def run(quick: bool = True, overrides: dict | None = None) -> CaseResult:
    cr = CaseResult("cluster_ensemble", "cluster-impact ensembles: default against the reference", "7, 4")
    seeds = range(1, 9)
    n = 100 if quick else 1000
    settings = wp.cluster_settings(quick)
    for E in (1000.0, 1.0e4):
        ref_label = "reference (dt_max/16, tol 1e-10)"
        ref = wp.ensemble(E, ref_label, settings[ref_label], quick, seeds)
        label = "default" if not overrides else "default+overrides"
        default = wp.ensemble(E, label, dict(overrides or {}), quick, seeds)
        sc = wp.score(default, ref, n)
        conf_label = "confirmation (dt_max/32, tol 1e-10)"
        conf = wp.score(wp.ensemble(E, conf_label, settings[conf_label], quick, seeds), ref, n)
        detail = {
            k: {"difference": v["difference"], "allowed": v["allowed"]} for k, v in sc["per_fom"].items()
        }
        cr.rows.append(
            row(
                f"cluster-impact E={E:g}: default setting within 2 combined SE of the reference (score)",
                0.0,
                sc["score"],
                1.0,
                kind="bound",
                section="7, 4",
                justification=WHY,
                notes=(
                    f"worst figure: {sc['worst']} "
                    f"({default['completed']}/{len(default['seeds'])} runs completed)"
                ),
                extra={"per_fom": detail},
            )
        )
        cr.rows.append(
            row(
                f"cluster-impact E={E:g}: reference confirmed by one more halving (dt_max/32 score)",
                0.0,
                conf["score"],
                1.0,
                kind="bound",
                section="4",
                justification="docs/model.md §4: the reference must be confirmed by halving Dt_max once more",
                notes=f"worst figure: {conf['worst']}",
                extra={
                    "per_fom": {
                        k: {"difference": v["difference"], "allowed": v["allowed"]}
                        for k, v in conf["per_fom"].items()
                    }
                },
            )
        )
    cr.notes.append("Ensembles are shared with the work-precision study (computed once per report).")
    return cr
