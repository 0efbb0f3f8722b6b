"""The converged reference of cluster-impact and every setting judged against it
(docs/model.md §10).

The impulse model's figures of merit move with the step (rigid multiple impacts at this
restitution have no unique limit), so the reference is a soft-contact ensemble converged
in its contact step and its stiffness:

* **Convergence.** At a stiffness k (from ``contact.max_overlap`` m at the reference
  approach speed) and a sub-step fraction f, the ensemble means agree with (k, f/2) and
  with (4k, f/2) (4k = max_overlap m/2) within two combined standard errors or 1 %
  relative, whichever is larger (absolute floors 0.01 for fractions, 0.002 m for
  lengths). The reference is the softest k for which that holds (searched from
  ``START_OVERLAP`` down by halving m).
* **Accuracy.** A setting is accurate for a field when its means agree with the
  reference's within two combined standard errors or 2 % relative (same floors).
* **Figures** (both populations, the remaining and the deposited particles): the
  deposition fraction, the layer thickness from the wall (x_wall - mean x), the standard
  deviations of x and of d, and mean d. Thickness, not mean x: its 2 % would be 0.12 m.
* **Ensembles** of at least 8 seeds (RSA packings). Each is stored as JSON under the
  cache folder (and each run under ``members/``, so an interrupted study resumes run by
  run) with the resolved scene, its hash, the code version and the provenance; a later
  study or report reuses an ensemble whose scene hash matches and whose code version does
  (:func:`reusable`: the same solver sources, or the same golden record). The scene hash
  is taken over the values that differ from their defaults (:func:`canonical_scene`).

``study(size)``: quick (CI) is 100 particles for 0.2 s at E = 1000 and 10^4; medium the
reference droplet (1000 particles) for 0.3 s at the same fields; full the reference scene
(1000 particles, 1 s) at E = 0, 10, 100, 1000, 10^4 and B = (0, 100, 0) with E = 10^4.
``python -m verify.studies.reference SIZE [--workers N] [--cache DIR]`` runs one and
writes its JSON and chart.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
import warnings
from pathlib import Path

import numpy as np

import solver
from solver.provenance import provenance, source_fingerprint
from solver.scene import load_setting

SEEDS = tuple(range(1, 9))
#: seeds per ensemble by size. The quick study's 100-sphere runs scatter so much that its
#: criterion is set by the standard errors, estimated from the seeds: with 8 the preset
#: default scored 1.29 at E = 10^4 (a deposition fraction 0.031 off, 2.6 combined SE),
#: with 16 and 24 seeds 0.62 and 0.58; the full size (1000 spheres) decides with 8.
SEEDS_BY_SIZE = {"quick": tuple(range(1, 17)), "medium": SEEDS, "full": SEEDS}
#: the settings the quick study (CI) scores: the default and the named settings; the
#: others are for the full study's chart
QUICK_SETTINGS = (
    "preset default",
    "soft (setting 'soft': 10 %)",
    "impulse, step limits",
    "impulse, no step limits",
    "paper-literal",
)
START_OVERLAP = 0.05
SUBSTEP = 0.025
MAX_HALVINGS = 3
CONVERGED_REL = 0.01
ACCURATE_REL = 0.02
FLOORS = {"fraction": 0.01, "length": 0.002}
#: (key, kind): computed for both populations
FIGURES = (
    ("deposition_fraction", "fraction"),
    ("thickness", "length"),
    ("std_x", "length"),
    ("mean_d", "length"),
    ("std_d", "length"),
)
POPULATIONS = ("all", "deposited")
SOFT = {"contact.model": "soft", "integrator.method": "respa", "contact.approach_speed": 50.0}
DT_MAX = 2.5e-3


def soft(max_overlap: float, substep: float) -> dict:
    return {**SOFT, "contact.max_overlap": max_overlap, "contact.substep_fraction": substep}


#: size -> (particles, duration in s)
SIZES = {"quick": (100, 0.2), "medium": (1000, 0.3), "full": (1000, 1.0)}


def base_overrides(size, E: float, B: float = 0.0) -> dict:
    """cluster-impact at field E (N/C, along x) and B (T, along y), with the particles and
    duration of ``size`` (:data:`SIZES`; True means quick, False full); fewer particles
    fill a droplet of the same packing fraction (R = 1 (N/1000)^(1/3)) and d_tar stays
    twice its radius."""
    if isinstance(size, bool):
        size = "quick" if size else "full"
    n, duration = SIZES[size]
    out: dict = {"field.E": [E, 0.0, 0.0], "field.B": [0.0, B, 0.0], "duration": duration}
    if n != 1000:
        r = (n / 1000) ** (1.0 / 3.0)
        out.update({"particles.count": n, "particles.sphere_radius": r, "output.d_tar": 2 * r})
    return out


def settings(quick) -> dict[str, dict | str]:
    """The settings judged against the reference (label -> overrides, or a marker for a
    soft setting relative to the reference's stiffness), in the order they are run: the
    soft candidates that may decide the default first, then the impulse model, then the
    settings only charted (they cannot be cheaper and accurate where a stiffer one is not)."""
    impulse = load_setting("impulse")
    free = {**impulse, **load_setting("no-step-limits")}
    every = {
        "preset default": {},
        "soft 2.5 %, t_c/20": soft(0.025, 0.05),
        "soft 1.25 %, t_c/20": soft(0.0125, 0.05),
        "soft 2x softer than the reference": "softer2",
        "soft (setting 'soft': 10 %)": load_setting("soft"),
        "impulse, step limits": impulse,
        "impulse, no step limits": free,
        "paper-literal": {**impulse, **load_setting("paper-literal"), "integrator.max_rejections": 200},
        "impulse dt_max/4": {**free, "integrator.dt_max": DT_MAX / 4, "integrator.dt0": DT_MAX / 4},
        "soft 4x softer than the reference": "softer4",
        "soft 3.5 %, t_c/20": soft(0.035, 0.05),
        "impulse dt_max/16": {**free, "integrator.dt_max": DT_MAX / 16, "integrator.dt0": DT_MAX / 16},
    }
    if quick in (True, "quick"):
        return {name: every[name] for name in QUICK_SETTINGS}
    return every


# --------------------------------------------------------------------------- ensembles


def figures(result: solver.RunResult) -> list[float]:
    """The compared figures of one run, in the order of ``FIGURE_NAMES``."""
    wall = result.scene.wall.x
    out = []
    for fom in (result.fom, result.fom_deposited):
        for key, _ in FIGURES:
            if key == "thickness":
                out.append(abs(wall - fom["mean_x"]) if fom["count"] else math.nan)
            else:
                out.append(float(fom[key]))
    return out


FIGURE_NAMES = tuple(f"{pop}:{key}" for pop in POPULATIONS for key, _ in FIGURES)
FIGURE_KINDS = tuple(kind for _ in POPULATIONS for _, kind in FIGURES)


#: keys only soft contacts (and their r-RESPA stepping) read: inert in an impulse scene
SOFT_ONLY_KEYS = (
    "contact.stiffness",
    "contact.max_overlap",
    "contact.approach_speed",
    "contact.tangential_stiffness",
    "contact.tangential_damping",
    "contact.substep_fraction",
    "contact.neighbour_skin",
    "integrator.outer_dt",
    "integrator.outer_displacement",
)


def canonical_scene(scene: solver.Scene) -> str:
    """The scene's physics as text: every value that differs from its key's default, tables
    present or not; the name and description left out. A key added later with a default
    that keeps the old behaviour leaves the text (and so the stored ensembles) unchanged,
    and so do the soft-contact keys in an impulse scene (:data:`SOFT_ONLY_KEYS`: the
    preset's soft stiffness may change without retiring the impulse model's ensembles)."""
    import dataclasses

    from solver.scene.tables import _TOP_DEFAULTS, TABLES

    data = solver.scene.scene_to_dict(scene)
    inert = () if scene.contact.model == "soft" else SOFT_ONLY_KEYS
    top = ("duration", "seed", "analysis")
    lines = [f"{k} = {json.dumps(data[k])}" for k in top if data[k] != _TOP_DEFAULTS[k]]
    for table, cls in TABLES.items():
        if table not in data:
            continue
        fields = dataclasses.fields(cls)
        defaults = {f.name: f.default for f in fields if f.default is not dataclasses.MISSING}
        lines.append(f"[{table}]")
        for key, value in data[table].items():
            if f"{table}.{key}" in inert:
                continue
            default = defaults.get(key, dataclasses.MISSING)
            same = default is not dataclasses.MISSING and json.dumps(value) == json.dumps(
                list(default) if isinstance(default, tuple) else default
            )
            if not same:
                lines.append(f"{key} = {json.dumps(value)}")
    return "\n".join(lines) + "\n"


def _scene_hash(scene: solver.Scene) -> str:
    return hashlib.sha256(canonical_scene(scene).encode()).hexdigest()[:16]


GOLDEN = Path(__file__).resolve().parents[2] / "tests" / "golden" / "golden.npz"


def code_version() -> dict:
    """What makes stored results reusable: the solver's source fingerprint and the hash of
    the golden record (tests/golden/golden.npz, checked bit for bit in CI). Code whose
    golden record is unchanged reproduces every golden row (impulse and soft cluster-impact
    at several fields, every integrator and preset) to the last bit, so its ensembles are
    the same; a change that alters any row re-records the file and retires the cache."""
    golden = hashlib.sha256(GOLDEN.read_bytes()).hexdigest()[:16] if GOLDEN.is_file() else None
    return {"source_fingerprint": source_fingerprint(), "golden_record": golden}


def reusable(stored: dict, version: dict) -> bool:
    """A stored ensemble or member made by the same code, or by code with the same golden record."""
    if stored.get("source_fingerprint") == version["source_fingerprint"]:
        return True
    return version["golden_record"] is not None and stored.get("golden_record") == version["golden_record"]


def _run_one(job: tuple[str, str | None]) -> tuple[list[float], float, str]:
    """One member of an ensemble (a top-level function, so a process pool can run it);
    ``job`` is (scene TOML, member file or None). A member file written by the same code
    version (:func:`reusable`) is read instead of running, so an interrupted study resumes
    run by run."""
    scene_toml, member = job
    version = code_version()
    if member is not None and Path(member).is_file():
        stored = json.loads(Path(member).read_text())
        if reusable(stored, version):
            return stored["values"], stored["cpu_seconds"], stored["status"]
    scene = solver.scene_from_toml(scene_toml)
    t0 = time.process_time()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the run keeps its warnings; the study needs none printed
        res = solver.run(scene)
    seconds = time.process_time() - t0
    values = figures(res) if res.status == "done" else [math.nan] * len(FIGURE_NAMES)
    if member is not None:
        Path(member).parent.mkdir(parents=True, exist_ok=True)
        record = {"values": values, "cpu_seconds": seconds, "status": res.status, "message": res.message}
        Path(member).write_text(json.dumps({**record, **version}, default=float))
    return values, seconds, res.status


WORKERS = 1
#: True: ensembles not stored are not run but marked missing (``--stored-only``: a study
#: still running elsewhere drawn as far as it has come)
STORED_ONLY = False


def ensemble(overrides: dict, seeds=SEEDS, cache: Path | None = None, log=None) -> dict:
    """Run (or reuse from ``cache``) one ensemble: means, standard errors, CPU seconds.
    ``WORKERS`` > 1 runs the members in a process pool."""
    scenes = [solver.load_scene("cluster-impact", {**overrides, "seed": int(s)}) for s in seeds]
    key = hashlib.sha256("".join(_scene_hash(s) for s in scenes).encode()).hexdigest()[:20]
    version = code_version()
    path = None
    if cache is not None:
        path = Path(cache) / f"{key}.json"
        if path.is_file():
            stored = json.loads(path.read_text())
            if reusable(stored, version):
                stored["reused"] = True
                return stored
    if STORED_ONLY:
        return {
            "key": key,
            "overrides": overrides,
            "missing": True,
            "mean": [math.nan] * len(FIGURE_NAMES),
            "se": [math.nan] * len(FIGURE_NAMES),
            "cpu_seconds_per_run": math.nan,
            "completed": 0,
            "reused": False,
        }
    members_dir = Path(cache) / "members" if cache is not None else None
    jobs = [
        (scene.to_toml(), str(members_dir / f"{_scene_hash(scene)}.json") if members_dir else None)
        for scene in scenes
    ]
    if WORKERS > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(WORKERS) as pool:
            members = list(pool.map(_run_one, jobs))
    else:
        members = [_run_one(job) for job in jobs]
    values = [m[0] for m in members]
    seconds = [m[1] for m in members]
    statuses = [m[2] for m in members]
    v = np.asarray(values, float)
    count = np.maximum(np.sum(np.isfinite(v), axis=0), 1)
    with warnings.catch_warnings():
        # a figure no run has (nothing deposited) is NaN on purpose; compare() handles it
        warnings.simplefilter("ignore", RuntimeWarning)
        mean = np.nanmean(v, axis=0).tolist()
        se = (np.nanstd(v, axis=0, ddof=1) / np.sqrt(count)).tolist()
    out = {
        "key": key,
        "overrides": overrides,
        "seeds": list(seeds),
        "figures": list(FIGURE_NAMES),
        "values": v.tolist(),
        "mean": mean,
        "se": se,
        "cpu_seconds_per_run": float(np.median(seconds)),
        "statuses": statuses,
        "completed": sum(s == "done" for s in statuses),
        "scene_hashes": [_scene_hash(s) for s in scenes],
        "scene_toml_first_seed": scenes[0].to_toml(),
        **version,
        "provenance": provenance(),
        "reused": False,
    }
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(out, default=float))
    if log:
        log(
            f"    ensemble {key}: {out['completed']}/{len(seeds)} done, "
            f"{out['cpu_seconds_per_run']:.2f} CPU s/run"
        )
    return out


def present(ens: dict) -> list[int]:
    """Per figure: in how many runs of ``ens`` it exists (a population's figures do not
    exist in a run where the population is empty). Synthetic ensembles without ``values``
    count every run where the mean is finite."""
    if "values" in ens:
        v = np.asarray(ens["values"], float).reshape(-1, len(FIGURE_NAMES))
        return np.sum(np.isfinite(v), axis=0).astype(int).tolist()
    runs = int(ens.get("completed", len(SEEDS)))
    return [runs if math.isfinite(_number(m)) else 0 for m in ens["mean"]]


def compare(a: dict, ref: dict, rel: float) -> dict:
    """Per figure: difference, allowed (max(2 combined SE, rel |ref|, floor)), score.

    A population's figure (all but its ``deposition_fraction``, which is defined, 0, in
    every run) exists only in the runs where the population is not empty. It is scored
    where both ensembles have it in at least half their runs. Where both have it in fewer
    (nothing deposits at E = 0; a few wall-touching spheres in one seed of eight in the B
    case) it is *sparse*: not scored, since a mean over one or two runs has no standard
    error, and whether the population exists at all is judged by its
    ``deposition_fraction``. Where one ensemble has it in most runs and the other in
    fewer than half, the two disagree (inf).
    """
    per = {}
    have_a, have_ref = present(a), present(ref)
    runs_a = max(int(a.get("completed", len(SEEDS))), 1)
    runs_ref = max(int(ref.get("completed", len(SEEDS))), 1)
    for k, name in enumerate(FIGURE_NAMES):
        ma, mr = _number(a["mean"][k]), _number(ref["mean"][k])
        sa, sr = _number(a["se"][k]), _number(ref["se"][k])
        se = math.hypot(sa, sr) if math.isfinite(sa + sr) else 0.0
        floor = FLOORS[FIGURE_KINDS[k]]
        allowed = max(2.0 * se, rel * abs(mr), floor) if math.isfinite(mr) else floor
        enough_a = 2 * have_a[k] >= runs_a and math.isfinite(ma)
        enough_ref = 2 * have_ref[k] >= runs_ref and math.isfinite(mr)
        sparse = not enough_a and not enough_ref
        if sparse:
            diff = 0.0
        elif enough_a and enough_ref:
            diff = ma - mr
        else:
            diff = math.inf
        per[name] = {
            "difference": diff,
            "allowed": allowed,
            "reference": mr,
            "mean": ma,
            "score": abs(diff) / allowed if math.isfinite(diff) else math.inf,
            "runs_with_figure": [have_a[k], have_ref[k]],
            "sparse": sparse,
            "absent_in_both": not math.isfinite(ma) and not math.isfinite(mr),
        }
    worst = max(per, key=lambda n: per[n]["score"])
    return {
        "per_figure": per,
        "score": per[worst]["score"],
        "worst": worst,
        "passed": bool(per[worst]["score"] <= 1.0),
    }


def _number(value) -> float:
    """A stored figure as a float (None, as JSON may write a missing one, is NaN)."""
    return math.nan if value is None else float(value)


# --------------------------------------------------------------------------- the study


def reference(base: dict, cache: Path | None, log=None, seeds=SEEDS) -> dict:
    """The softest converged soft-contact ensemble for one field (see the docstring)."""
    m = START_OVERLAP
    tried = []
    for _ in range(MAX_HALVINGS + 1):
        a = ensemble({**base, **soft(m, SUBSTEP)}, seeds, cache=cache, log=log)
        b = ensemble({**base, **soft(m, SUBSTEP / 2)}, seeds, cache=cache, log=log)
        c = ensemble({**base, **soft(m / 2, SUBSTEP / 2)}, seeds, cache=cache, log=log)
        if any(e.get("missing") for e in (a, b, c)):
            raise ValueError(f"stored-only: the convergence search at max_overlap {m:g} is not stored")
        step = compare(a, b, CONVERGED_REL)
        stiff = compare(a, c, CONVERGED_REL)
        tried.append(
            {
                "max_overlap": m,
                "substep_fraction": SUBSTEP,
                "substep_halved": step,
                "stiffness_4x": stiff,
                "converged": step["passed"] and stiff["passed"],
            }
        )
        if step["passed"] and stiff["passed"]:
            return {
                "converged": True,
                "max_overlap": m,
                "substep_fraction": SUBSTEP,
                "ensemble": a,
                "tried": tried,
            }
        m /= 2
    # never converged: the stiffest, finest ensemble run stands in, marked so
    return {
        "converged": False,
        "max_overlap": m,
        "substep_fraction": SUBSTEP / 2,
        "ensemble": c,
        "tried": tried,
    }


def preset_overlap() -> float | None:
    """``contact.max_overlap`` of the ``cluster-impact`` preset where its default is soft
    contacts with the stiffness set by the overlap, else None."""
    contact = solver.load_scene("cluster-impact").contact
    if contact.model != "soft" or contact.stiffness > 0:
        return None
    return contact.max_overlap


def fields(quick) -> list[tuple[float, float]]:
    if quick in (True, "quick", "medium"):
        return [(1000.0, 0.0), (1.0e4, 0.0)]
    return [(0.0, 0.0), (10.0, 0.0), (100.0, 0.0), (1000.0, 0.0), (1.0e4, 0.0), (1.0e4, 100.0)]


#: where the stiffness and the sub-step are searched (the strongest plain fields: the
#: largest impact speeds and loads); the other fields use the stiffest stiffness found there
CONVERGENCE_FIELDS = ((1000.0, 0.0), (1.0e4, 0.0))


def study(quick=True, cache: Path | None = None, log=print, only_fields=None) -> dict:
    """Reference per field, every setting's score and cost, and the cheapest accurate one.
    ``quick``: True ("quick"), False ("full") or a size name of :data:`SIZES`.

    The convergence pair (sub-step halved; stiffness quadrupled) is run at
    :data:`CONVERGENCE_FIELDS`; the reference at every field is the soft ensemble at the
    stiffest of the stiffnesses that converged there, or at the preset default's stiffness
    (at the reference sub-step) where that is stiffer (the quick study's 100-sphere search
    stops at 2.5 %, softer than the 1.25 % default)."""
    size = ("quick" if quick else "full") if isinstance(quick, bool) else quick
    out: dict = {
        "quick": size == "quick",
        "size": size,
        "particles": SIZES[size][0],
        "duration": SIZES[size][1],
        "fields": [],
        "criterion": {
            "converged": f"within max(2 combined SE, {CONVERGED_REL:.0%} relative, floors)",
            "accurate": f"within max(2 combined SE, {ACCURATE_REL:.0%} relative, floors)",
            "floors": FLOORS,
            "seeds": len(SEEDS_BY_SIZE[size]),
        },
    }
    labels = settings(size)
    seeds = SEEDS_BY_SIZE[size]
    searched = {}
    for E, B in CONVERGENCE_FIELDS:
        log(f"  cluster-impact convergence at E = {E:g}, B = {B:g} ({size})")
        searched[(E, B)] = reference(base_overrides(size, E, B), cache, log, seeds)
    stiffest = min(searched.values(), key=lambda r: (r["max_overlap"], r["substep_fraction"]))
    m, substep = stiffest["max_overlap"], stiffest["substep_fraction"]
    converged = all(r["converged"] for r in searched.values())
    # never softer than the preset's default: a stiffer setting is judged by a reference at
    # least as converged as itself (stiffer than a converged stiffness is converged too)
    default_overlap = preset_overlap()
    out["reference_stiffened_to_default"] = default_overlap is not None and default_overlap < m
    if out["reference_stiffened_to_default"]:
        m, substep = default_overlap, min(substep, SUBSTEP)
    out["reference_max_overlap"] = m
    out["reference_substep_fraction"] = substep
    out["reference_converged"] = converged
    rows = []
    for E, B in only_fields or fields(size):
        log(f"  cluster-impact reference at E = {E:g}, B = {B:g} ({size})")
        base = base_overrides(size, E, B)
        found = searched.get((E, B))
        ens = ensemble({**base, **soft(m, substep)}, seeds, cache=cache, log=log)
        if ens.get("missing"):
            raise ValueError(f"stored-only: the reference ensemble at E = {E:g}, B = {B:g} is not stored")
        ref = {
            "converged": found["converged"] if found else converged,
            "max_overlap": m,
            "substep_fraction": substep,
            "tried": found["tried"] if found else [],
            "searched_here": found is not None,
        }
        rows.append((base, {"E": E, "B": B, "reference": ref, "reference_ensemble": ens, "settings": {}}))
    # setting by setting over every field, so that an interrupted study has the first
    # settings complete (resumed, the stored members are reused)
    for label, over in labels.items():
        log(f"  setting: {label}")
        if over == "softer4":
            over = soft(4 * m, SUBSTEP)
        elif over == "softer2":
            over = soft(2 * m, SUBSTEP)
        for base, row in rows:
            ens = ensemble({**base, **over}, seeds, cache=cache, log=log)
            if ens.get("missing"):
                row["settings"][label] = {
                    "missing": True,
                    "score": math.nan,
                    "worst": "-",
                    "accurate": False,
                    "cpu_seconds_per_run": math.nan,
                    "completed": 0,
                    "per_figure": {},
                    "overrides": over,
                    "reused": False,
                }
                continue
            sc = compare(ens, row["reference_ensemble"], ACCURATE_REL)
            row["settings"][label] = {
                "score": sc["score"],
                "worst": sc["worst"],
                "accurate": sc["passed"],
                "cpu_seconds_per_run": ens["cpu_seconds_per_run"],
                "completed": ens["completed"],
                "per_figure": sc["per_figure"],
                "overrides": over,
                "reused": ens["reused"],
                "key": ens.get("key"),
            }
    for _, row in rows:
        ens = row["reference_ensemble"]
        row["settings"]["soft reference"] = {
            "score": 0.0,
            "worst": "-",
            "accurate": True,
            "completed": ens["completed"],
            "cpu_seconds_per_run": ens["cpu_seconds_per_run"],
            "per_figure": {},
            "overrides": soft(m, substep),
            "reused": ens["reused"],
        }
        out["fields"].append(row)
    out["cheapest_accurate"] = cheapest_accurate(out)
    out["missing"] = sorted(
        {name for f in out["fields"] for name, e in f["settings"].items() if e.get("missing")}
    )
    return out


def cheapest_accurate(out: dict) -> dict:
    """The cheapest fixed setting accurate at every field (summed CPU seconds), or None.

    A candidate has the same overrides at every field: the settings relative to the
    reference qualify since the reference's stiffness is the same at every field, and the
    reference itself qualifies (accurate by its convergence), so it is the answer when
    nothing cheaper is accurate everywhere."""
    names = out["fields"][0]["settings"].keys() if out["fields"] else []
    best, cost = None, math.inf
    for name in names:
        rows = [f["settings"][name] for f in out["fields"]]
        if any(r.get("overrides") != rows[0].get("overrides") for r in rows):
            continue  # not one setting: it differs from field to field
        if name == "soft reference" and not out.get("reference_converged", True):
            continue
        if all(r["accurate"] for r in rows):
            c = sum(r["cpu_seconds_per_run"] for r in rows)
            if c < cost:
                best, cost = name, c
    same = []
    if best is not None:
        for first, rest in identical_settings(out, names).items():
            if best in (first, *rest):
                same = [n for n in (first, *rest) if n != best]
    return {"setting": best, "same_as": same, "cpu_seconds_per_run_summed": cost if best else None}


def identical_settings(out: dict, names) -> dict[str, list[str]]:
    """``names`` grouped by scene: first name -> the later names whose ensembles have the
    same key at every field (the preset default and the candidate it was chosen from).
    A setting without a key at some field (missing, or the reference) stands alone."""
    groups: dict[str, list[str]] = {}
    keys_of: dict[str, list] = {}
    for name in names:
        keys = [f["settings"][name].get("key") for f in out["fields"]]
        first = None if None in keys else next((n for n, k in keys_of.items() if k == keys), None)
        if first is None:
            groups[name], keys_of[name] = [], keys
        else:
            groups[first].append(name)
    return groups


def cheapest_label(cheapest: dict) -> str | None:
    """The cheapest accurate setting's name, with the names identical to it."""
    name = cheapest["setting"]
    if name and cheapest.get("same_as"):
        name += " (= " + ", ".join(cheapest["same_as"]) + ")"
    return name


def chart(out: dict, path: Path) -> Path:
    """Work-precision chart: CPU seconds per run against the worst figure's score, one
    marker per setting, one fill per field, with the accuracy line (score 1)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    names = [n for n in (out["fields"][0]["settings"] if out["fields"] else []) if n != "soft reference"]
    # a setting that is the same scene as an earlier one is drawn once, under both names
    aliases = identical_settings(out, names)
    names = list(aliases)
    markers = "osD^v<>PX*hd"
    tab20 = plt.get_cmap("tab20").colors
    colours = [tab20[(2 * k) % 20 + (k // 10) % 2] for k in range(len(names))]
    fills = ["full", "none", "left", "bottom", "right", "top"]
    fig, ax = plt.subplots(figsize=(10.5, 5.4))
    for k, name in enumerate(names):
        for m, f in enumerate(out["fields"]):
            entry = f["settings"][name]
            # JSON stores an infinite score (a population one ensemble lacks) as null
            score = _number(entry["score"])
            if entry.get("missing") or not math.isfinite(score):
                continue
            ax.plot(
                max(score, 1e-2),
                entry["cpu_seconds_per_run"],
                markers[k % len(markers)],
                color=colours[k],
                fillstyle=fills[m % len(fills)],
                ms=8,
                mew=1.5,
                alpha=0.9,
            )
    ax.axvline(1.0, color="k", lw=1, ls="--")
    ax.text(0.97, 0.98, "accurate", transform=ax.get_xaxis_transform(), ha="right", va="top", fontsize=9)
    ax.text(1.03, 0.98, "not accurate", transform=ax.get_xaxis_transform(), ha="left", va="top", fontsize=9)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("worst figure's score against the soft reference (1 = at the limit: 2 combined SE or 2 %)")
    ax.set_ylabel("CPU seconds per run (one core)")
    size = f"{out.get('particles', 100)} particles, {out.get('duration', 0.2):g} s"
    ax.set_title(
        f"cluster-impact: cost against accuracy ({size}, {out['criterion']['seeds']} seeds per ensemble)",
        fontsize=10,
    )

    def label(name):
        missing = sum(bool(f["settings"][name].get("missing")) for f in out["fields"])
        text = " = ".join([name, *aliases[name]])
        return text + (f" ({missing} of {len(out['fields'])} fields not run yet)" if missing else "")

    handles = [
        Line2D(
            [],
            [],
            marker=markers[k % len(markers)],
            color=colours[k],
            ls="",
            ms=7,
            label=label(name),
        )
        for k, name in enumerate(names)
    ]
    handles += [
        Line2D(
            [],
            [],
            marker="o",
            color="0.4",
            ls="",
            ms=7,
            fillstyle=fills[m % len(fills)],
            label=f"E = {f['E']:g} N/C" + (f", B = {f['B']:g} T" if f["B"] else ""),
        )
        for m, f in enumerate(out["fields"])
    ]
    ax.legend(handles=handles, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def case_chart(case: dict, out: Path) -> dict:
    """The report's chart of the cluster_ensemble case: the work-precision chart."""
    study = case["data"]["study"]
    name = "wp_cluster_reference.png"
    chart(study, Path(out) / name)
    cheapest = cheapest_label(study["cheapest_accurate"])
    return {
        "file": name,
        "title": "cluster-impact: cost against accuracy, every setting against the soft reference "
        "(docs/model.md §10)",
        "reading": (
            f"Left of the dashed line a setting is accurate at that field; the cheapest accurate at "
            f"every field is {cheapest}."
            if cheapest
            else "No setting is accurate at every field."
        ),
    }


def main(argv=None) -> int:
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m verify.studies.reference", description=__doc__.splitlines()[0]
    )
    parser.add_argument("size", choices=tuple(SIZES), help="quick (CI), medium or full (hours of CPU)")
    parser.add_argument("--workers", type=int, default=1, help="processes per ensemble (default 1)")
    parser.add_argument("--cache", default="docs/verification/ensembles", help="folder of stored ensembles")
    parser.add_argument("--out", default="docs/verification", help="folder for reference-SIZE.json and .png")
    parser.add_argument(
        "--stored-only",
        action="store_true",
        help="run nothing: draw the study from the stored ensembles, the others marked missing",
    )
    args = parser.parse_args(argv)
    global WORKERS, STORED_ONLY
    WORKERS = max(1, args.workers)
    STORED_ONLY = args.stored_only
    try:
        out = study(args.size, cache=Path(args.cache), log=lambda m: print(m, flush=True))
    except ValueError as exc:  # --stored-only and a needed ensemble is not stored
        print(f"python -m verify.studies.reference: error: {exc} (in {args.cache})", file=sys.stderr)
        return 2
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / f"reference-{args.size}.json").write_text(json.dumps(out, default=float, indent=1))
    chart(out, folder / f"reference-{args.size}.png")
    print(json.dumps(out["cheapest_accurate"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
