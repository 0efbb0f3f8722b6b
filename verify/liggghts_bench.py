"""LIGGGHTS as a second code for soft contacts: its input, its run, its dump, its speed.

Solver-independent (numpy and the standard library only): the verify case
``verify/cases/liggghts.py`` drives it with the solver's scene, ``solver/bench.py`` calls
:func:`ns_per_particle_step`.

**The matching contact law.** The project's soft contacts (docs/model.md 10) are a linear
spring-dashpot F_n = max(0, k_n delta + c_n delta'), c_n = 2 zeta sqrt(k_n m_eff), with
Cundall-Strack friction, k_t = 2/7 k_n and c_t = c_n. LIGGGHTS 3.8's ``hooke`` normal
model (``src/normal_model_hooke.h``) computes, per contact,

    k_n = 16/15 sqrt(r_eff) Y_eff (15 m_eff V^2 / (16 sqrt(r_eff) Y_eff))^(1/5)
    gamma_n = sqrt(4 m_eff k_n / (1 + (pi / ln e)^2))          (N s/m)
    F_n = k_n delta - gamma_n v_n,  set to 0 where negative only with ``limitForce on``

with Y_eff = 1 / ((1 - nu_i^2)/Y_i + (1 - nu_j^2)/Y_j), V = ``characteristicVelocity``,
e = ``coefficientRestitution``, r_eff = a_i a_j/(a_i + a_j) (wall: a_i) and m_eff =
m_i m_j/(m_i + m_j) (wall: m_i); k_t = k_n, times 2/7 with ``ktToKnUser on``; gamma_t =
gamma_n (``tangential_damping`` is on by default). So, for equal spheres of radius a and
mass m (:func:`hooke_materials`):

* the same k_n for pairs and the wall: Y_eff solved from the formula for each (the
  particle type's Young's modulus from the pair, the wall type's from the wall contact);
* the same damping: gamma_n = 2 zeta' sqrt(k_n m_eff) with zeta' = -ln e/sqrt(pi^2 +
  ln^2 e), the unclipped formula; ours is the zeta at which the *clipped* model bounces with
  the law's e (``solver.laws.soft.damping_ratio``). Setting e' = exp(-pi zeta /
  sqrt(1 - zeta^2)) makes zeta' = zeta, hence the same c_n for pairs and the wall. LIGGGHTS
  refuses e' <= 0.05 (a sanity check that no setting lifts), i.e. zeta > 0.690, a clipped e
  below 0.214: e = 0.5 gives e' = 0.4363, but e = 0.2 (zeta = 0.7312) would need e' = 0.0345,
  so there ``hooke/stiffness`` with ``absolute_damping on`` takes k_n, k_t and c_n, c_t per
  type pair directly (:class:`Hooke`; both models give bit-identical impacts at e = 0.5);
* ``limitForce on`` clips F_n at zero as ours does, so both bounce with e, not e';
* ``ktToKnUser on``: k_t = 2/7 k_n; gamma_t = gamma_n, as ours (c_t = c_n), or
  ``tangential_damping off`` for c_t = 0.

``hard_particles yes`` lifts the Young's-modulus sanity check (Y ~ 1e10 Pa here). The wall
fix takes the model's settings after its geometry (``primitive type 2 xplane X limitForce
on ...``; before it LIGGGHTS stops with "wrong keyword order").

**Where the codes still differ.** Tangential (``src/tangential_model_history.h``):
LIGGGHTS limits only the spring part k_t xi to mu |F_n| and adds the dashpot -gamma_t v_t,
unlimited, whenever the spring part is within the limit, as in every contact's first step;
ours limits spring and dashpot together. With c_t = c_n (k_n of 5 % overlap at 50 m/s) a
sphere sliding on the wall at 5 m/s gets -38 kN in LIGGGHTS's first step instead of -200 N
and slides 1.4 to 3.6 % short (dt 2e-6 to 5e-6 s), and the cluster's deposit spreads a
third to 40 % less (mean d, 200 spheres at 0.1 s); with c_t = 0
(``tangential_damping off``) both are the same Cundall-Strack spring with a Coulomb cut
(LIGGGHTS projects xi on the tangent plane, ours also keeps its length), so the comparison
uses c_t = 0. LIGGGHTS has one friction coefficient: compare with mu_s = mu_d. Stepping:
its velocity Verlet evaluates the dashpot with the half-step velocity and has no
start-of-contact correction, so its restitution's error is first order in the step and
depends on the arrival phase.

Rotation is frozen with ``fix nve`` (the torques are computed and ignored, omega stays 0),
as the model ignores rotation. The field q E where x >= x_from is ``fix addforce`` in a
region (LIGGGHTS re-tests the region every step, as ours does every sub-step). The wall is
``fix wall/gran`` on the plane x = x_wall with the same law (wall material = type 2).
The window (|y|, |z| <= window/2) is applied to the final state (ours removes particles at
the step they cross; they are far from the rest by then).

**Speed** (:func:`ns_per_particle_step`): a deposit settled on the wall by the field, then
timed, with and without subnormals flushed to zero (FTZ/DAZ set in MXCSR by a tiny
LD_PRELOADed library compiled with ``cc``): as a deposit comes to rest, decaying velocities
and shear histories become subnormal floats. Measured here (idle 2-core Xeon, 1000 spheres,
one core): settled deposits at 1 % and 5 % overlap ran 1.3x and 1.5x slower than with
FTZ/DAZ (a Hertz deposit had shown 4.6x), the 10 % one no slower after 0.3 s.
"""

from __future__ import annotations

import math
import os
import re
import resource
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Poisson's ratio given to both types (it only enters Y_eff, which is solved for)
POISSON = 0.3


def executable() -> str | None:
    """The ``liggghts`` binary on PATH (Debian package ``liggghts``), or None."""
    return shutil.which("liggghts")


def unavailable_reason() -> str | None:
    """Why LIGGGHTS cannot be run here, or None when it can."""
    if executable() is None:
        return "liggghts is not installed (Debian: apt-get install --no-install-recommends liggghts)"
    return None


# --------------------------------------------------------------------------- the contact law


def unclipped_restitution_for(zeta: float) -> float:
    """The e' whose unclipped damping ratio -ln e'/sqrt(pi^2 + ln^2 e') equals zeta (0 <= zeta < 1)."""
    if zeta <= 0.0:
        return 1.0
    if zeta >= 1.0:
        raise ValueError(
            f"damping ratio {zeta:g} >= 1: LIGGGHTS's hooke damping cannot reach it "
            "(a clipped restitution below about 0.13)"
        )
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def hooke_stiffness(youngs_eff: float, r_eff: float, m_eff: float, velocity: float) -> float:
    """LIGGGHTS 3.8 ``hooke`` k_n (N/m) from Y_eff, r_eff, m_eff and the characteristic velocity."""
    s = math.sqrt(r_eff)
    return 16.0 / 15.0 * s * youngs_eff * (15.0 * m_eff * velocity**2 / (16.0 * s * youngs_eff)) ** 0.2


def youngs_eff_for(k_n: float, r_eff: float, m_eff: float, velocity: float) -> float:
    """The Y_eff (Pa) at which :func:`hooke_stiffness` gives k_n."""
    return (k_n / ((16.0 / 15.0) ** 0.8 * r_eff**0.4 * (m_eff * velocity**2) ** 0.2)) ** 1.25


@dataclass(frozen=True)
class Hooke:
    """LIGGGHTS parameters that reproduce a clipped linear spring-dashpot between equal spheres
    (radius a, mass m) and against the wall: k_n, k_t = 2/7 k_n, c_n = c_t = 2 zeta sqrt(k_n
    m_eff) with m_eff = m/2 (pairs) and m (wall), Coulomb friction mu.

    ``model = "hooke"``: LIGGGHTS's material-based model, with the Young's moduli and the
    coefficientRestitution e' that its formulas map to these k_n and c_n (see the module
    docstring); refused by LIGGGHTS for e' <= 0.05 (its sanity check), i.e. zeta > 0.690.
    ``model = "hooke/stiffness"``: the same law with k_n, k_t, gamman_abs and gammat_abs
    given per type pair directly (``absolute_damping on``), for any zeta.
    """

    k_n: float  # N/m, pairs and wall
    zeta: float  # damping ratio, pairs and wall
    radius: float  # m
    mass: float  # kg
    friction: float  # coefficientFriction (mu_s = mu_d)
    model: str = "hooke"
    tangential_damping: bool = True  # c_t = c_n (True) or 0
    velocity: float = 50.0  # characteristicVelocity (m/s), only enters hooke's k_n
    poisson: float = POISSON
    tangential_ratio: float = 2.0 / 7.0

    def __post_init__(self):
        if self.model not in ("hooke", "hooke/stiffness"):
            raise ValueError(f"model {self.model!r}: allowed hooke, hooke/stiffness")
        if abs(self.tangential_ratio - 2.0 / 7.0) > 1e-12 and self.model == "hooke":
            raise ValueError("hooke has k_t = k_n or 2/7 k_n (ktToKnUser) only; use hooke/stiffness")

    @property
    def restitution(self) -> float:
        """hooke's coefficientRestitution e' (its unclipped damping formula gives zeta)."""
        return unclipped_restitution_for(self.zeta)

    def youngs(self) -> tuple[float, float]:
        """(particle type, wall type) Young's moduli (Pa) at which hooke's k_n is k_n for both."""
        nu = 1.0 - self.poisson**2
        y_pair = youngs_eff_for(self.k_n, self.radius / 2.0, self.mass / 2.0, self.velocity)
        y_wall = youngs_eff_for(self.k_n, self.radius, self.mass, self.velocity)
        y1 = 2.0 * nu * y_pair
        rest = 1.0 / y_wall - nu / y1
        if rest <= 0.0:
            raise ValueError("no wall Young's modulus gives the pair's k_n at the wall")
        return y1, nu / rest

    def damping(self) -> tuple[float, float]:
        """(pair, wall) c_n in N s/m."""
        return (
            2.0 * self.zeta * math.sqrt(self.k_n * self.mass / 2.0),
            2.0 * self.zeta * math.sqrt(self.k_n * self.mass),
        )

    def lines(self) -> list[str]:
        """The property/global fixes and the pair style line (the wall fix reuses the model)."""
        mu = _f(self.friction)
        out = []
        if self.model == "hooke":
            y1, y2 = self.youngs()
            e = self.restitution
            out += [
                f"fix m1 all property/global youngsModulus peratomtype {_f(y1)} {_f(y2)}",
                f"fix m2 all property/global poissonsRatio peratomtype {_f(self.poisson)} {_f(self.poisson)}",
                "fix m3 all property/global coefficientRestitution peratomtypepair 2 "
                + " ".join([_f(e)] * 4),
                f"fix m5 all property/global characteristicVelocity scalar {_f(self.velocity)}",
            ]
        else:
            cp, cw = self.damping()
            kt = self.tangential_ratio * self.k_n
            damping = f"{_f(cp)} {_f(cw)} {_f(cw)} {_f(cw)}"  # 1-1 pairs, 1-2 the wall (2-2 unused)
            out += [
                "fix m1 all property/global kn peratomtypepair 2 " + " ".join([_f(self.k_n)] * 4),
                "fix m2 all property/global kt peratomtypepair 2 " + " ".join([_f(kt)] * 4),
                f"fix m3 all property/global gamman_abs peratomtypepair 2 {damping}",
                f"fix m5 all property/global gammat_abs peratomtypepair 2 {damping}",
            ]
        out.append("fix m4 all property/global coefficientFriction peratomtypepair 2 " + " ".join([mu] * 4))
        return out

    def settings(self) -> str:
        """The model's on/off settings (pair style and wall fix)."""
        damping = "on" if self.tangential_damping else "off"
        if self.model == "hooke":
            return f"tangential_damping {damping} limitForce on ktToKnUser on"
        return f"tangential_damping {damping} absolute_damping on limitForce on"

    def check(self) -> dict:
        """k_n, c_n and zeta that LIGGGHTS's formulas give for a pair and a wall contact."""
        out = {}
        if self.model == "hooke":
            nu = 1.0 - self.poisson**2
            y1, y2 = self.youngs()
            y11 = 1.0 / (2.0 * nu / y1)
            y12 = 1.0 / (nu / y1 + nu / y2)
            ln_e = math.log(self.restitution)
            for name, y, r, m in (
                ("pair", y11, self.radius / 2, self.mass / 2),
                ("wall", y12, self.radius, self.mass),
            ):
                kn = hooke_stiffness(y, r, m, self.velocity)
                gamma = math.sqrt(4.0 * m * kn / (1.0 + (math.pi / ln_e) ** 2))
                out[name] = {
                    "k_n": kn,
                    "k_t": 2.0 / 7.0 * kn,
                    "c_n": gamma,
                    "c_t": gamma if self.tangential_damping else 0.0,
                    "zeta": gamma / (2.0 * math.sqrt(kn * m)),
                }
        else:
            for name, c, m in (
                ("pair", self.damping()[0], self.mass / 2),
                ("wall", self.damping()[1], self.mass),
            ):
                out[name] = {
                    "k_n": self.k_n,
                    "k_t": self.tangential_ratio * self.k_n,
                    "c_n": c,
                    "c_t": c if self.tangential_damping else 0.0,
                    "zeta": c / (2.0 * math.sqrt(self.k_n * m)),
                }
        return out


def hooke_materials(
    k_n: float,
    zeta: float,
    radius: float,
    mass: float,
    friction: float,
    velocity: float = 50.0,
    model: str | None = None,
    tangential_damping: bool = True,
) -> Hooke:
    """The :class:`Hooke` parameters for k_n (N/m) and damping ratio zeta; ``model`` None:
    ``hooke`` where LIGGGHTS's sanity check accepts its e' (> 0.05), else ``hooke/stiffness``."""
    if model is None:
        model = "hooke" if zeta < 1.0 and unclipped_restitution_for(zeta) > 0.05 else "hooke/stiffness"
    return Hooke(k_n, zeta, radius, mass, friction, model, tangential_damping, velocity)


# --------------------------------------------------------------------------- input and run


@dataclass(frozen=True)
class Setup:
    """One LIGGGHTS run of equal spheres against a wall plane at x = wall_x (domain x < wall_x).

    positions, velocities: (N, 3) in m and m/s; force: the field force q E (N) on every
    particle with x >= x_from (None: nowhere); ``steps`` steps of dt (s), in one ``run``
    (see :func:`input_script` for why not in chunks).
    """

    positions: np.ndarray
    velocities: np.ndarray
    radius: float
    density: float
    materials: Hooke
    dt: float
    steps: int
    wall_x: float = 6.0
    force: tuple[float, float, float] | None = None
    x_from: float = -math.inf
    skin: float = 0.01
    thermo: int = 0


def _f(x: float) -> str:
    return repr(float(x))


def input_script(s: Setup, dump: str, extra: str = "") -> str:
    """The LIGGGHTS input of a :class:`Setup`; the final state goes to ``dump`` (dump custom:
    id x y z vx vy vz, 17 digits). ``extra`` is inserted before the run (e.g. computes).

    One ``run`` command: the set-up force evaluation at the start of every ``run`` does not
    advance the shear histories, and a sliding contact, whose spring was cut back to exactly
    mu F_n, then counts as sticking and gets the unlimited tangential dashpot -gamma_t v_t
    for the first half kick (measured: -8.4 kN instead of -200 N on a sliding sphere). So
    particles are not deleted on their way out of the window in chunks of runs; the caller
    drops those outside the window at the end.
    """
    m = s.materials
    P = np.asarray(s.positions, float).reshape(-1, 3)
    V = np.asarray(s.velocities, float).reshape(-1, 3)
    lo = P.min(axis=0) - 4.0 * s.radius
    hi = P.max(axis=0) + 4.0 * s.radius
    hi[0] = max(hi[0], s.wall_x + 2.0 * s.radius)
    lines = [
        "# generated by verify/liggghts_bench.py",
        "atom_style granular",
        "atom_modify map array",
        "boundary m m m",
        "newton off",
        "communicate single vel yes",
        "units si",
        f"region box block {_f(lo[0])} {_f(hi[0])} {_f(lo[1])} {_f(hi[1])} {_f(lo[2])} {_f(hi[2])} units box",
        "create_box 2 box",
        f"neighbor {_f(s.skin)} bin",
        "neigh_modify delay 0 every 1 check yes",
        "hard_particles yes",
        *m.lines(),
        f"pair_style gran model {m.model} tangential history {m.settings()}",
        "pair_coeff * *",
        f"timestep {_f(s.dt)}",
        # the wall fix takes the model settings after the geometry (before it: "wrong keyword order")
        f"fix wall all wall/gran model {m.model} tangential history primitive type 2 xplane {_f(s.wall_x)} "
        + m.settings(),
    ]
    lines += [f"create_atoms 1 single {_f(x)} {_f(y)} {_f(z)} units box" for x, y, z in P]
    lines.append(f"set group all diameter {_f(2.0 * s.radius)} density {_f(s.density)}")
    if np.all(V == V[0]):
        lines.append(f"velocity all set {_f(V[0, 0])} {_f(V[0, 1])} {_f(V[0, 2])} units box")
    else:
        lines += [f"set atom {k + 1} vx {_f(v[0])} vy {_f(v[1])} vz {_f(v[2])}" for k, v in enumerate(V)]
    if s.force is not None:
        lo_x = "INF" if not math.isfinite(s.x_from) else _f(s.x_from)
        lines.append(f"region field block {lo_x} INF INF INF INF INF units box")
        lines.append(
            f"fix field all addforce {_f(s.force[0])} {_f(s.force[1])} {_f(s.force[2])} region field"
        )
    lines.append("fix integr all nve")
    lines.append("compute ke all ke")
    lines.append("thermo_style custom step atoms c_ke")
    lines.append(f"thermo {s.thermo if s.thermo else max(s.steps, 1)}")
    lines.append("thermo_modify lost ignore norm no")
    if extra:
        lines.append(extra)
    lines.append(f"run {s.steps}")
    lines.append(f"dump fin all custom 1 {dump} id x y z vx vy vz")
    lines.append('dump_modify fin format "%d %.17g %.17g %.17g %.17g %.17g %.17g"')
    lines.append("run 0")
    return "\n".join(lines) + "\n"


@dataclass
class Output:
    ids: np.ndarray  # (n,) atom ids, 1-based (atom k+1 is input particle k)
    positions: np.ndarray  # (n, 3)
    velocities: np.ndarray  # (n, 3)
    loop_seconds: list  # "Loop time" of every run command
    loop_steps: list
    stdout: str
    seconds: float  # wall time of the process
    cpu_seconds: float  # its CPU time (user + system)


def parse_dump(path: str | Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ids, positions (n, 3), velocities (n, 3)) of a ``dump custom id x y z vx vy vz``
    file's last snapshot, sorted by id."""
    lines = Path(path).read_text().splitlines()
    starts = [k for k, line in enumerate(lines) if line.startswith("ITEM: ATOMS")]
    if not starts:
        raise ValueError(f"{path}: no 'ITEM: ATOMS' section")
    k = starts[-1]
    cols = lines[k].split()[2:]
    rows = [line.split() for line in lines[k + 1 :] if line.strip() and not line.startswith("ITEM:")]
    data = np.array(rows, float).reshape(-1, len(cols))
    col = {c: data[:, i] for i, c in enumerate(cols)}
    order = np.argsort(col["id"], kind="stable")
    ids = col["id"][order].astype(np.int64)
    P = np.stack([col["x"], col["y"], col["z"]], axis=1)[order]
    V = np.stack([col["vx"], col["vy"], col["vz"]], axis=1)[order]
    return ids, P, V


_LOOP = re.compile(r"Loop time of ([0-9.eE+-]+) on \d+ procs for (\d+) steps")


def run(
    s: Setup,
    extra: str = "",
    env: dict | None = None,
    timeout: float = 3600.0,
    workdir: str | Path | None = None,
) -> Output:
    """Run LIGGGHTS (one process, no mpirun) on a :class:`Setup`; raises RuntimeError with
    the tail of its output when it fails."""
    exe = executable()
    if exe is None:
        raise RuntimeError(unavailable_reason())
    with tempfile.TemporaryDirectory(prefix="liggghts-", dir=workdir) as tmp:
        script = Path(tmp) / "in.run"
        dump = Path(tmp) / "final.dump"
        script.write_text(input_script(s, str(dump), extra))
        t0 = time.perf_counter()
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        proc = subprocess.run(
            [exe, "-in", str(script), "-log", "none", "-echo", "none"],
            cwd=tmp,
            capture_output=True,
            text=True,
            timeout=timeout,
            env={**os.environ, "OMPI_MCA_btl_vader_single_copy_mechanism": "none", **(env or {})},
        )
        seconds = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        if proc.returncode != 0 or not dump.exists():
            tail = (proc.stdout + proc.stderr)[-2000:]
            raise RuntimeError(f"liggghts failed (exit {proc.returncode}):\n{tail}")
        ids, P, V = parse_dump(dump)
    loops = _LOOP.findall(proc.stdout)
    return Output(
        ids, P, V, [float(a) for a, _ in loops], [int(b) for _, b in loops], proc.stdout, seconds, cpu
    )


# --------------------------------------------------------------------------- speed

_FTZ_SOURCE = """\
#include <xmmintrin.h>
/* flush subnormal results to zero (FTZ, bit 15) and treat subnormal inputs as zero (DAZ, bit 6) */
__attribute__((constructor)) static void ftz_daz(void) { _mm_setcsr(_mm_getcsr() | 0x8040); }
"""


def ftz_library(directory: str | Path | None = None) -> str | None:
    """Compile (once per directory) a shared library whose constructor sets FTZ/DAZ; its path,
    or None where there is no C compiler."""
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        return None
    directory = Path(directory or tempfile.gettempdir()) / f"liggghts-ftz-{os.getuid()}"
    directory.mkdir(parents=True, exist_ok=True)
    lib = directory / "libftz.so"
    if not lib.exists():
        src = directory / "ftz.c"
        src.write_text(_FTZ_SOURCE)
        tmp = directory / f"libftz.{os.getpid()}.so"
        proc = subprocess.run(
            [cc, "-O2", "-shared", "-fPIC", "-o", str(tmp), str(src)], capture_output=True, text=True
        )
        if proc.returncode != 0:
            return None
        tmp.replace(lib)
    return str(lib)


def droplet(count: int, radius: float, sphere_radius: float, center, seed: int) -> np.ndarray:
    """Random sequential addition of ``count`` spheres in a ball (numpy only; the solver's own
    packing can be passed to :func:`ns_per_particle_step` instead)."""
    rng = np.random.default_rng(seed)
    placed = np.zeros((0, 3))
    c = np.asarray(center, float)
    while placed.shape[0] < count:
        p = rng.uniform(-1.0, 1.0, 3) * (sphere_radius - radius)
        if p @ p > (sphere_radius - radius) ** 2:
            continue
        if placed.shape[0] and np.min(((placed - p) ** 2).sum(axis=1)) < (2.0 * radius) ** 2:
            continue
        placed = np.vstack([placed, p])
    return placed + c


def contacts_per_particle(positions: np.ndarray, radius: float, wall_x: float) -> float:
    """(2 x touching pairs + wall contacts) / N of equal spheres (N, 3), wall at x = wall_x."""
    P = np.asarray(positions, float).reshape(-1, 3)
    n = P.shape[0]
    pairs = 0
    for i in range(n - 1):
        d2 = ((P[i + 1 :] - P[i]) ** 2).sum(axis=1)
        pairs += int(np.count_nonzero(d2 < (2.0 * radius) ** 2))
    wall = int(np.count_nonzero(P[:, 0] + radius > wall_x))
    return (2.0 * pairs + wall) / n if n else math.nan


def lattice_deposit(
    n_side: int = 10, radius: float = 0.05, wall_x: float = 6.0, squeeze: float = 1e-5
) -> np.ndarray:
    """n_side^3 spheres on a simple cubic lattice against the wall x = wall_x (domain x <
    wall_x), touching along x and overlapping by ``squeeze`` radii across (so that the
    lateral contacts are contacts; at 1e-5 radii and k_n ~ 2e8 N/m their 100 N are held by
    friction under the column's load): 6 contacts inside, (6 n^3 - 6 n^2 + n^2) / n^3 = 5.5
    per particle for n = 10, the wall included. Positions (N, 3) in m."""
    k = np.arange(n_side, dtype=float)
    x = wall_x - radius - 2.0 * radius * k
    yz = (k - 0.5 * (n_side - 1)) * 2.0 * radius * (1.0 - squeeze)
    X, Y, Z = np.meshgrid(x, yz, yz, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def ns_per_particle_step(
    k_n: float,
    dt: float,
    positions: np.ndarray | None = None,
    velocities: np.ndarray | None = None,
    *,
    deposit: str = "impact",
    radius: float = 0.05,
    density: float = 2000.0,
    zeta: float = 0.25527563764865224,
    friction: float = 0.2,
    force: float = 1000.0,
    wall_x: float = 6.0,
    x_from: float | None = None,
    speed: float = 50.0,
    settle: float = 0.3,
    steps: int = 20000,
    tangential_damping: bool = True,
    flush_subnormals: bool | None = None,
) -> dict:
    """LIGGGHTS 3.8 on one core (no MPI ranks): ns per particle-step on a settled deposit.

    The deposit (equal spheres of ``radius`` m, ``density`` kg/m^3, rotation frozen with
    ``fix nve``) rests on the wall x = ``wall_x`` (domain x < wall_x), pressed by ``force`` N
    along +x where x >= ``x_from``, with ``hooke`` contacts of stiffness k_n (N/m), k_t = 2/7
    k_n, damping ratio ``zeta`` (default: the clipped model's e = 0.5), c_t = c_n
    (``tangential_damping``), friction mu and ``limitForce on``. Where it comes from:

    * ``positions`` (N, 3) given (e.g. the solver's own deposit, to time the same
      particles): they start there with ``velocities`` (default at rest), field from
      ``x_from`` (default: everywhere);
    * ``deposit = "impact"`` (default): the reference scene without the near field, 1000
      spheres (numpy RSA in a ball of radius 1 m at wall_x - 2) hitting the wall at ``speed``
      m/s, field from x = wall_x - 1; without the near field the deposit is a spread layer
      (about 3 contacts per particle);
    * ``deposit = "lattice"``: :func:`lattice_deposit` (10^3 spheres, 5.5 contacts per
      particle, squeezed across so that each lateral contact pushes a tenth of ``force``,
      which friction holds), at rest, field everywhere.

    After ``settle`` s at the step dt (s) the deposit is at rest; then ``steps`` more steps are
    timed by LIGGGHTS's own "Loop time" of that run (start-up and settling excluded). Mind
    subnormals (see the module docstring): ``flush_subnormals`` None measures both, as is and with FTZ/DAZ set
    in MXCSR by an LD_PRELOADed library (skipped where there is no C compiler: see "note");
    True only the latter, False only the former.

    The loop time is wall-clock: on a loaded machine it includes the time LIGGGHTS waited for
    a core (``Output.cpu_seconds`` has the CPU time of a whole run, for a subtraction).

    Returns {"ns_per_particle_step" (as is, or None), "ns_per_particle_step_ftz" (or None),
    "wall_s", "wall_s_ftz" (the timed loops), "contacts_per_particle" (2 x touching pairs +
    wall contacts, per particle, at the end), "particles", "steps", "dt_s", "k_n",
    "settle_s", "deposit", "model", "note"}. Raises RuntimeError where liggghts is missing or
    fails.
    """
    if positions is not None:
        P = np.asarray(positions, float).reshape(-1, 3)
        V = np.zeros_like(P) if velocities is None else np.asarray(velocities, float).reshape(-1, 3)
        deposit = "given"
        x_from = -math.inf if x_from is None else x_from
    elif deposit == "impact":
        P = droplet(1000, radius, 1.0, (wall_x - 2.0, 0.0, 0.0), 1)
        V = np.tile([speed, 0.0, 0.0], (P.shape[0], 1))
        x_from = wall_x - 1.0 if x_from is None else x_from
    elif deposit == "lattice":
        # lateral overlaps whose force (k_n x overlap) is a tenth of the load: held by friction
        P = lattice_deposit(10, radius, wall_x, squeeze=0.1 * force / (k_n * 2.0 * radius))
        V = np.zeros_like(P)
        x_from = -math.inf if x_from is None else x_from
    else:
        raise ValueError(f"deposit {deposit!r}: allowed impact, lattice (or pass positions)")
    n = P.shape[0]
    mass = density * 4.0 / 3.0 * math.pi * radius**3
    mat = hooke_materials(
        k_n, zeta, radius, mass, friction, speed, model="hooke", tangential_damping=tangential_damping
    )
    settle_steps = max(1, int(round(settle / dt)))
    timed = Setup(
        P,
        V,
        radius,
        density,
        mat,
        dt,
        steps,
        wall_x,
        (force, 0.0, 0.0),
        x_from,
        skin=0.2 * radius,
        thermo=steps,
    )
    extra = f"run {settle_steps}"  # the settling run; the timed run follows it
    out: dict = {
        "particles": n,
        "steps": steps,
        "dt_s": dt,
        "k_n": k_n,
        "settle_s": settle_steps * dt,
        "deposit": deposit,
        "ns_per_particle_step": None,
        "ns_per_particle_step_ftz": None,
        "model": f"pair_style gran model hooke tangential history {mat.settings()}; fix nve",
        "note": "",
    }
    variants = []
    if flush_subnormals is not True:
        variants.append(("", None))
    if flush_subnormals is not False:
        lib = ftz_library()
        if lib is None:
            out["note"] = "no C compiler: FTZ/DAZ not measured"
        else:
            variants.append(("_ftz", {"LD_PRELOAD": lib}))
    for suffix, env in variants:
        res = run(timed, extra=extra, env=env)
        if len(res.loop_steps) < 2 or res.loop_steps[1] != steps:
            raise RuntimeError("liggghts: the timed run is missing from its output")
        out["ns_per_particle_step" + suffix] = res.loop_seconds[1] / (steps * n) * 1e9
        out["wall_s" + suffix] = res.loop_seconds[1]
        out["contacts_per_particle"] = contacts_per_particle(res.positions, radius, wall_x)
    return out


def block_deposit(
    side: int = 10, radius: float = 0.05, wall_x: float = 6.0, overlap: float = 0.002
) -> np.ndarray:
    """The loaded block of ``solver.bench.contact_substep_benchmark``: side^3 spheres on a
    simple cubic lattice, overlapping their neighbours and the wall by ``overlap`` radii.
    Positions (N, 3) in m."""
    gap = 2.0 * radius * (1.0 - overlap)
    grid = np.arange(side) * gap
    x, y, z = np.meshgrid(
        wall_x - radius * (1.0 - overlap) - grid, grid - grid.mean(), grid - grid.mean(), indexing="ij"
    )
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def liggghts_ns_per_particle_step(
    positions: np.ndarray | None = None,
    *,
    k_n: float | None = None,
    dt: float | None = None,
    radius: float = 0.05,
    density: float = 2000.0,
    force: float = 1.0e4,
    steps: int = 1000,
    settle_steps: int = 10,
    repeats: int = 3,
    flush_subnormals: bool = False,
) -> float:
    """LIGGGHTS's ns per particle-step on the deposit that ``solver.bench`` times ours on.

    Defaults are that benchmark's: :func:`block_deposit` (1000 spheres, overlaps 0.2 % of a
    radius), at rest, pressed by q E = 10^4 N along +x, k_n of 1 % overlap at 50 m/s between
    two reference spheres (5.24e9 N/m), steps of t_c / 40, ``settle_steps`` steps before the
    ``steps`` timed ones (ours: 10 sub-steps, then 5 x 200); the median of ``repeats`` runs
    (about 0.6 s each; LIGGGHTS's start-up is not in the figure). ``hooke`` with k_t = 2/7 k_n, the
    damping of e = 0.5 (clipped), c_t = c_n, mu = 0.2, ``fix nve``, one core. As is by default
    (numba does not flush subnormals either); ``flush_subnormals`` sets FTZ/DAZ (a C compiler
    is needed; otherwise RuntimeError). For a settled deposit, where subnormals matter, and
    both figures at once, see :func:`ns_per_particle_step`. Raises RuntimeError without
    liggghts.

    Mind that block: its lateral overlaps of 0.2 % of a radius push k_n delta = 1e6 N, 100x
    the load, so it is not at rest and flies apart (LIGGGHTS: 5.5 contacts per particle after
    50 steps, 0.8 after 210, none after 1010), and most timed steps have few contacts. A
    block that stays loaded: ``ns_per_particle_step(k_n, dt, deposit="lattice")``.
    """
    mass = density * 4.0 / 3.0 * math.pi * radius**3
    if k_n is None:
        k_n = 0.5 * mass * (50.0 / (0.01 * radius)) ** 2
    if dt is None:
        dt = math.pi * math.sqrt(0.5 * mass / k_n) / 40.0
    P = block_deposit(10, radius) if positions is None else positions
    key = "ns_per_particle_step_ftz" if flush_subnormals else "ns_per_particle_step"
    times = []
    for _ in range(max(1, repeats)):
        res = ns_per_particle_step(
            k_n,
            dt,
            P,
            radius=radius,
            density=density,
            force=force,
            x_from=5.0,
            settle=settle_steps * dt,
            steps=steps,
            flush_subnormals=flush_subnormals,
        )
        if res[key] is None:
            raise RuntimeError(res["note"] or "not measured")
        times.append(res[key])
    return float(np.median(times))
