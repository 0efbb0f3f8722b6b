"""Slurm for real: `python -m sweep submit` against the single-node Slurm of slurm/local-cluster.sh.

Tests that need Slurm skip with the reason where it is not running and cannot be started
(it is started only with CI=true, as root, where apt or Slurm is there); with CI=true they
fail instead of skipping. The script-rendering tests need no Slurm.

Time: about 3-4 minutes, most of it the requeue test (a job with --time 00:02:00 that gets
Slurm's warning signal, checkpoints, is requeued and completes on its second run).
"""

from __future__ import annotations

import functools
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
from sweep_common import ENV, ROOT, SMALL

import sweep
from sweep.cli import main as sweep_main
from sweep.submit import checkpoint_timing, parse_time

LOCAL_CLUSTER = ROOT / "slurm" / "local-cluster.sh"
PY = sys.executable
IN_CI = os.environ.get("CI") == "true"


# points of one to a few seconds each (two kinds: E = 1000 and E = 10000), REPLICAS of each
SLOW = """
[sweep]
name = "slow"
base = "cluster-impact"
replicas = REPLICAS

[overrides]
"particles.count" = 500
"particles.sphere_radius" = 0.9
duration = 0.8

[grid]
E = [1000, 10000]
restitution = [0.5]
"""


def note(message: str) -> None:
    """Evidence for the test log (shown with -s or -rA)."""
    print(f"[test_slurm {time.strftime('%H:%M:%S')}] {message}", flush=True)


# ---------------------------------------------------------------- the cluster


def _run(cmd: list[str], timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=kw.pop("env", ENV), **kw)


def _answers() -> bool:
    if not shutil.which("sinfo"):
        return False
    try:
        out = _run(["sinfo", "-h", "-o", "%T"], timeout=20)
    except (OSError, subprocess.SubprocessError):
        return False
    return out.returncode == 0 and bool(re.search(r"idle|mix|alloc", out.stdout))


@functools.cache
def slurm_problem() -> str | None:
    """None when a Slurm cluster answers (started here if allowed), else why not."""
    if _answers():
        return None
    if not IN_CI:
        return (
            "no Slurm cluster answers (sinfo) and CI is not 'true'; start the local one with "
            "'slurm/local-cluster.sh start --yes' (root) to run these tests"
        )
    if os.geteuid() != 0:
        return "Slurm is not running and slurm/local-cluster.sh needs root to start it"
    if not (shutil.which("apt-get") or shutil.which("slurmctld") or Path("/usr/sbin/slurmctld").exists()):
        return "Slurm is not installed and there is no apt-get to install it"
    try:
        proc = _run(["bash", str(LOCAL_CLUSTER), "start"], timeout=900)
    except subprocess.TimeoutExpired:
        return "slurm/local-cluster.sh start did not finish in 15 minutes"
    if proc.returncode != 0 or not _answers():
        tail = " ".join((proc.stdout + proc.stderr).split()[-40:])
        return f"slurm/local-cluster.sh start failed (exit {proc.returncode}): {tail}"
    return None


@pytest.fixture(scope="module")
def slurm():
    problem = slurm_problem()
    if problem:
        if IN_CI:
            pytest.fail(f"CI=true but the Slurm tests cannot run: {problem}")
        pytest.skip(problem)
    cpus = _run(["sinfo", "-h", "-o", "%c"]).stdout.split()
    if not cpus or int(cpus[0].rstrip("+")) < 2:
        pytest.fail(f"the Slurm node needs at least 2 CPUs for the 2-rank jobs (sinfo: {cpus})")
    config = _run(["scontrol", "show", "config"]).stdout
    match = re.search(r"^JobCompLoc\s*=\s*(\S+)", config, re.M)
    return {"jobcomp": Path(match.group(1)) if match and match.group(1).startswith("/") else None}


@pytest.fixture(scope="module")
def warm_kernels(tmp_path_factory):
    """Compile (or load) the kernels in this process first, so the jobs only load the cache."""
    from sweep.grid import load_sweep
    from sweep.point import run_point

    spec = tmp_path_factory.mktemp("warm") / "warm.toml"
    spec.write_text(SMALL)
    sw = load_sweep(spec)
    run_point(sw.points[-1], sw.base_dict)


def submit(args: list[str], timeout: float = 120) -> str:
    proc = _run([PY, "-m", "sweep", "submit", *args], timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    job_id = proc.stdout.strip()
    assert job_id.isdigit(), proc.stdout
    note(f"submitted job {job_id}: {proc.stderr.strip()}")
    return job_id


def squeue(job_id: str) -> str:
    return _run(["squeue", "-h", "-j", job_id, "-o", "%i %T %M %l %r %j"], timeout=30).stdout.strip()


def wait_gone(job_id: str, timeout: float, poll=None) -> list[str]:
    """Poll squeue until the job has left the queue; the distinct lines seen, in order."""
    seen: list[str] = []
    deadline = time.time() + timeout
    while time.time() < deadline:
        line = squeue(job_id)
        if not line:
            return seen
        if not seen or seen[-1].split()[1:2] != line.split()[1:2] or len(seen) < 3:
            seen.append(line)
            note(f"squeue: {line}")
        if poll is not None:
            poll(line)
        time.sleep(1.0)
    _run(["scancel", job_id])
    raise AssertionError(f"job {job_id} still in the queue after {timeout:.0f} s: {seen[-3:]}")


def jobcomp(cluster: dict, job_id: str) -> list[str]:
    path = cluster["jobcomp"]
    if path is None or not path.exists():
        return []
    lines = [ln for ln in path.read_text(errors="replace").splitlines() if ln.startswith(f"JobId={job_id} ")]
    for ln in lines:
        note(
            "jobcomp: "
            + " ".join(
                t
                for t in ln.split()
                if t.split("=")[0]
                in ("JobId", "Name", "JobState", "StartTime", "EndTime", "ExitCode", "TimeLimit")
            )
        )
    return lines


def runs(path: Path) -> list[dict]:
    with h5py.File(path, "r", locking=False) as f:
        return [json.loads(r) for r in f["runs"][()]]


def rows(path: Path) -> int:
    try:
        with h5py.File(path, "r", locking=False) as f:
            return int(f["results"].shape[0])
    except (OSError, KeyError):
        return 0


def log_of(out: Path, job_id: str) -> str:
    log = Path(f"{out}.slurm-{job_id}.log")
    names = sorted(p.name for p in out.parent.iterdir())
    assert log.exists(), f"no job log next to the results file: {names}"
    return log.read_text()


def fom_table(path: Path):
    frame = sweep.load(path)
    keep = ["point_id", "status"] + [c for c in frame.columns if c.startswith(("fom_", "dep_"))]
    return frame[keep].set_index("point_id").sort_index()


# ---------------------------------------------------------------- rendering (no Slurm needed)

HOSTILE_NAME = "x; rm -rf /"
HOSTILE_DIR = "we ird \"dir\" 'q'; $(touch PWNED) `touch PWNED2` %j #c"


def sbatch_arguments(line: str) -> list[str]:
    """The arguments sbatch reads from an ``#SBATCH`` line (its rules: "..." groups, a backslash
    escapes the next character, an unquoted # starts a comment, whitespace separates)."""
    assert line.startswith("#SBATCH ")
    args, cur, quoted, escaped, have = [], [], False, False, False
    for ch in line[len("#SBATCH ") :]:
        if escaped:
            cur.append(ch)
            escaped = False
        elif ch == "\\":
            escaped, have = True, True
        elif ch == '"':
            quoted, have = not quoted, True
        elif ch == "#" and not quoted:
            break
        elif ch.isspace() and not quoted:
            if have or cur:
                args.append("".join(cur))
            cur, have = [], False
        else:
            cur.append(ch)
            have = True
    assert not quoted and not escaped, f"unbalanced quoting in {line!r}"
    if have or cur:
        args.append("".join(cur))
    return args


def render(capsys, args: list[str]) -> tuple[int, str, str]:
    rc = sweep_main(["submit", *args])
    out, err = capsys.readouterr()
    return rc, out, err


def hostile_setup(tmp_path: Path) -> tuple[Path, Path]:
    folder = tmp_path / HOSTILE_DIR
    folder.mkdir()
    spec = folder / "sweep 'one'.toml"
    spec.write_text(SMALL)
    return spec, folder / 'res"ults; $(id).h5'


@pytest.mark.parametrize("requeue", [False, True])
def test_dry_run_is_safe_for_hostile_names(tmp_path, capsys, requeue):
    spec, out = hostile_setup(tmp_path)
    extra = ["--requeue"] if requeue else []
    rc, script, err = render(
        capsys,
        [
            str(spec),
            "--out",
            str(out),
            "--job-name",
            HOSTILE_NAME,
            "--nodes",
            "1",
            "--ntasks-per-node",
            "2",
            "--time",
            "00:10:00",
            "--partition",
            "debug",
            "--account",
            "proj-1.a",
            *extra,
            "--dry-run",
        ],
    )
    assert rc == 0, err
    path = tmp_path / "job.sh"
    path.write_text(script)
    syntax = subprocess.run(["bash", "-n", str(path)], capture_output=True, text=True)
    assert syntax.returncode == 0, syntax.stderr
    # every #SBATCH line holds exactly one option, with the value given
    options = {}
    for line in script.splitlines():
        if line.startswith("#SBATCH"):
            parsed = sbatch_arguments(line)
            assert len(parsed) == 1 and parsed[0].startswith("--"), line
            key, _, value = parsed[0].partition("=")
            options[key] = value
    assert options["--job-name"] == HOSTILE_NAME
    assert options["--output"] == str(out).replace("%", "%%") + ".slurm-%j.log"
    assert options["--time"] == "00:10:00" and options["--partition"] == "debug"
    assert options["--account"] == "proj-1.a" and options["--ntasks-per-node"] == "2"
    assert ("--requeue" in options) == requeue and ("--signal" in options) == requeue
    if requeue:
        grace, lead = checkpoint_timing(600)
        assert options["--signal"] == f"B:USR1@{lead}"
    # run it with stand-ins for srun/scontrol/sbatch: the arguments arrive intact, nothing runs
    fake = tmp_path / "bin"
    fake.mkdir()
    argv_file = tmp_path / "srun.argv"
    record = shlex.quote(str(argv_file))
    (fake / "srun").write_text(f"#!/bin/bash\nprintf '%s\\0' \"$@\" > {record}\nexit 0\n")
    (fake / "scontrol").write_text("#!/bin/bash\necho 'KillWait                = 30 sec'\n")
    (fake / "sbatch").write_text("#!/bin/bash\nexit 1\n")
    for f in fake.iterdir():
        f.chmod(0o755)
    env = {
        **ENV,
        "PATH": f"{fake}{os.pathsep}{ENV['PATH']}",
        "SLURM_JOB_ID": "7",
        "SLURM_NTASKS": "2",
        "SLURM_JOB_NODELIST": "localhost",
    }
    run = subprocess.run(
        ["bash", str(path)], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120
    )
    assert run.returncode == 0, run.stdout + run.stderr
    argv = argv_file.read_text().split("\0")[:-1]
    assert argv[:6] == ["--mpi=pmi2", "--kill-on-bad-exit=1", PY, "-m", "sweep", "run"]
    assert argv[6:9] == [str(spec), "--out", str(out)] and argv[9] == "--grace"
    assert not list(tmp_path.rglob("PWNED*"))


@pytest.mark.parametrize(
    "args, message",
    [
        (["--time", "1:00"], "HH:MM:SS"),
        (["--time", "00:61:00"], "below 60"),
        (["--time", "00:00:00"], "longer than zero"),
        (["--time", "1-25:00:00"], "below 24"),
        (["--nodes", "0"], "--nodes"),
        (["--ntasks-per-node", "-2"], "--ntasks-per-node"),
        (["--partition", "a b"], "--partition"),
        (["--partition", "debug;rm"], "--partition"),
        (["--account", "a/b"], "--account"),
        (["--job-name", "a\nb"], "control characters"),
        (["--job-name", "tab\there"], "control characters"),
        (["--requeue", "--time", "00:01:00"], "at least 00:02:00"),
    ],
)
def test_bad_values_are_refused(tmp_path, capsys, args, message):
    spec = tmp_path / "s.toml"
    spec.write_text(SMALL)
    rc, out, err = render(capsys, [str(spec), "--out", str(tmp_path / "r.h5"), *args, "--dry-run"])
    assert rc == 2 and out == ""
    assert err.startswith("error:") and message in err and len(err.strip().splitlines()) == 1, err


def test_bad_sweep_and_results_files_are_refused(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(SMALL)
    bad = tmp_path / "bad.toml"
    bad.write_text("[sweep]\nbase = 'cluster-impact'\n[grid]\nE = []\n")
    unplaceable = tmp_path / "full.toml"
    unplaceable.write_text(
        SMALL.replace('"particles.count" = 40', '"particles.count" = 4000\n"particles.max_attempts" = 2000')
    )
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    for args, message in [
        ([str(tmp_path / "missing.toml"), "--out", str(tmp_path / "r.h5")], "no such file"),
        ([str(bad), "--out", str(tmp_path / "r.h5")], "non-empty list"),
        ([str(unplaceable), "--out", str(tmp_path / "r.h5")], "random sequential addition"),
        ([str(spec), "--out", str(tmp_path / "no" / "r.h5")], "folder does not exist"),
        ([str(spec), "--out", str(tmp_path)], "is a folder"),
        ([str(spec), "--out", str(other)], "not a sweep results file"),
        ([str(spec), "--out", str(tmp_path / "new\nline.h5")], "control characters"),
    ]:
        rc, out, err = render(capsys, [*args, "--dry-run"])
        assert rc == 2 and message in err and len(err.strip().splitlines()) == 1, (args, err)


def test_time_limits():
    assert parse_time("00:02:00") == 120 and parse_time("1-00:00:00") == 86400
    assert parse_time("100:00:00") == 360000
    grace, lead = checkpoint_timing(120)
    assert lead - grace >= 30 and 120 - lead - 60 >= 0  # the warning never comes before the start
    grace, lead = checkpoint_timing(4 * 3600)
    assert grace == 300 and lead == 330
    grace, _ = checkpoint_timing(3600, point_wall_time=20)
    assert grace == 35


def test_stale_mpich_segments_are_the_unused_ones(tmp_path):
    from sweep.submit import stale_mpich_segments

    for name in ("mpich_shm_dead_0", "mpich_shm_live_0", "other_0"):
        (tmp_path / name).write_bytes(b"\0" * 4096)
    holder = subprocess.Popen(
        [
            PY,
            "-c",
            "import mmap, sys, time; f = open(sys.argv[1], 'r+b'); "
            "m = mmap.mmap(f.fileno(), 4096); f.close(); print('up', flush=True); "
            "time.sleep(60)",
            str(tmp_path / "mpich_shm_live_0"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "up"
        assert stale_mpich_segments(tmp_path) == [tmp_path / "mpich_shm_dead_0"]
    finally:
        holder.kill()
        holder.wait()


# ---------------------------------------------------------------- real jobs


def test_quick_sweep_job_completes(tmp_path, slurm, warm_kernels):
    spec = tmp_path / "small.toml"
    spec.write_text(SMALL)
    out = tmp_path / "results.h5"
    job = submit(
        [
            str(spec),
            "--out",
            str(out),
            "--ntasks-per-node",
            "2",
            "--time",
            "00:05:00",
            "--job-name",
            "quick sweep",
        ]
    )
    seen = wait_gone(job, timeout=180)
    assert seen and seen[0].split()[0] == job
    log = log_of(out, job)
    note("job log:\n" + log)
    assert "sweep complete" in log and "completed: 12 points" in log
    frame = sweep.load(out)
    assert len(frame) == 12 and (frame["status"] == "done").all()
    assert set(frame["rank"]) == {0, 1}
    (run,) = runs(out)
    assert run["job_id"] == job and run["mpi_size"] == 2 and run["outcome"] == "completed"
    assert Path(f"{out}.sbatch").read_text().startswith("#!/bin/bash")
    comp = jobcomp(slurm, job)
    if slurm["jobcomp"] is not None:
        assert comp and "JobState=COMPLETED" in comp[-1] and "ExitCode=0:0" in comp[-1]


def test_plain_srun_is_refused_as_mislaunch(tmp_path, slurm, warm_kernels):
    spec = tmp_path / "small.toml"
    spec.write_text(SMALL)
    out = tmp_path / "x.h5"
    log = tmp_path / "mislaunch.log"
    command = shlex.join(["srun", "-n", "2", PY, "-m", "sweep", "run", str(spec), "--out", str(out)])
    proc = _run(
        [
            "sbatch",
            "--parsable",
            "--ntasks=2",
            "--time=00:05:00",
            f"--output={log}",
            "--job-name=mislaunch",
            f"--wrap={command}",
        ]
    )
    assert proc.returncode == 0, proc.stderr
    job = proc.stdout.strip().split(";")[0]
    wait_gone(job, timeout=120)
    text = log.read_text()
    exit_code = re.search(r"ExitCode=(\d+):", _run(["scontrol", "show", "job", job, "-o"]).stdout)
    note(f"plain srun, job {job}: exit code {exit_code and exit_code.group(1)}; log:\n{text}")
    assert exit_code and exit_code.group(1) == "2", text
    assert text.count("mis-launched") == 2 and "--mpi=pmi2" in text  # each copy refuses
    assert not out.exists() and not Path(f"{out}.lock").exists()


def _step_daemons(job: str) -> bool:
    """Whether a slurmstepd of this job still runs on this (the only) node."""
    pattern = re.compile(rf"^slurmstepd: \[{job}\.")
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            text = cmdline.read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if pattern.match(text):
            return True
    return False


def slow_spec(folder: Path, replicas: int) -> Path:
    spec = folder / f"slow-{replicas}.toml"
    spec.write_text(SLOW.replace("REPLICAS", str(replicas)))
    return spec


@pytest.fixture(scope="module")
def requeued(tmp_path_factory, slurm, warm_kernels):
    """A sweep with --time 00:02:00 --requeue, run until complete; what the test checks."""
    from sweep.grid import load_sweep
    from sweep.point import run_point

    tmp = tmp_path_factory.mktemp("requeue")
    # calibrate: one process, no contention, is the fastest a point can go; with this many
    # points the first run cannot finish before Slurm's warning (at most 75 s in)
    one = load_sweep(slow_spec(tmp, 1))
    walls = [run_point(p, one.base_dict)[0]["wall_time_s"] for p in (one.points[0], *one.points)]
    per_point = (min(walls[0], walls[1]) + walls[2]) / 2
    replicas = min(200, max(10, math.ceil(2 * 80 / per_point / 2)))
    spec = slow_spec(tmp, replicas)
    out = tmp / "requeue.h5"
    note(f"calibration: {per_point:.2f} s per point on one process; {2 * replicas} points")
    start = time.time()
    job = submit(
        [
            str(spec),
            "--out",
            str(out),
            "--ntasks-per-node",
            "2",
            "--time",
            "00:02:00",
            "--requeue",
            "--job-name",
            "requeue test",
        ]
    )
    released = []

    def poll(line: str) -> None:
        # Slurm holds a requeued job ~2 minutes (BeginTime) so that the first run's step
        # daemons finish first (a new step 0 of the same job reuses their socket names: a
        # release while one still exits breaks the new step's PMI2 at MPI_Finalize). Release
        # it once they are gone here, and give the second run room to finish (the first one
        # had the 2-minute limit and the warning).
        fields = line.split()
        if len(fields) > 4 and fields[1] == "PENDING" and fields[4] == "BeginTime" and not released:
            deadline = time.time() + 60
            while time.time() < deadline and _step_daemons(job):
                time.sleep(0.5)
            time.sleep(2)
            upd = _run(["scontrol", "update", f"JobId={job}", "StartTime=now", "TimeLimit=00:06:00"])
            released.append(upd.returncode)
            note(
                f"released the requeued job {job} (scontrol update StartTime=now TimeLimit=00:06:00: "
                f"exit {upd.returncode} {upd.stderr.strip()})"
            )

    seen = wait_gone(job, timeout=480, poll=poll)
    elapsed = time.time() - start
    note(f"requeue job {job} done in {elapsed:.0f} s")
    return {
        "spec": spec,
        "out": out,
        "job": job,
        "seen": seen,
        "elapsed": elapsed,
        "released": released,
        "points": 2 * replicas,
        "jobcomp": jobcomp(slurm, job),
        "log": log_of(out, job),
    }


def test_requeue_checkpoints_and_completes_on_the_second_run(requeued, slurm):
    out, job = requeued["out"], requeued["job"]
    note("job log:\n" + requeued["log"])
    history = sweep.load(out, history=True)
    assert len(history) == requeued["points"] and history["point_id"].is_unique  # none lost, none twice
    assert (history["status"] == "done").all()
    info = runs(out)
    note(
        "runs: " + "; ".join(f"{r['outcome']} ({r.get('finished')} points, job {r['job_id']})" for r in info)
    )
    assert len(info) >= 2 and info[0]["outcome"] == "checkpointed" and info[-1]["outcome"] == "completed"
    assert all(r["job_id"] == job for r in info)  # the same job, requeued
    assert info[0]["finished"] > 0 and info[0]["left"] > 0
    log = requeued["log"]
    assert "received SIGUSR1" in log and "sweep: received SIGUSR1" in log
    assert "requeueing" in log and "run 2:" in log and "sweep complete" in log
    assert requeued["released"] == [0]
    states = [line.split()[1] for line in requeued["seen"]]
    assert "RUNNING" in states and "PENDING" in states[states.index("RUNNING") :]
    if slurm["jobcomp"] is not None:
        comp = requeued["jobcomp"]
        assert len(comp) >= 2 and "JobState=COMPLETED" in comp[-1]


def test_scancel_leaves_a_resumable_file(tmp_path, requeued, slurm):
    """scancel: SIGTERM to the batch script and every task; the sweep checkpoints (exit 3),
    the cancelled job is not requeued, and a plain run resumes to the same numbers."""
    spec = slow_spec(tmp_path, 8)  # a subset of the requeue test's points (same ids)
    out = tmp_path / "cancel.h5"
    job = submit(
        [
            str(spec),
            "--out",
            str(out),
            "--ntasks-per-node",
            "2",
            "--time",
            "00:05:00",
            "--requeue",
            "--job-name",
            "cancel test",
        ]
    )
    deadline = time.time() + 120
    while rows(out) < 4 and time.time() < deadline:
        time.sleep(0.5)
    assert rows(out) >= 4, squeue(job)
    note(f"squeue before scancel: {squeue(job)}")
    _run(["scancel", job])
    wait_gone(job, timeout=90)
    log = log_of(out, job)
    note("job log:\n" + log)
    assert "received SIGTERM" in log and "sweep: checkpointed" in log and "not requeued" in log
    partial = sweep.load(out)  # readable
    assert 4 <= len(partial) < 16 and (partial["status"] == "done").all()
    last = runs(out)[-1]
    assert last["outcome"] == "checkpointed" and last["job_id"] == job
    assert not Path(f"{out}.lock").exists()
    if slurm["jobcomp"] is not None:
        assert "JobState=CANCELLED" in jobcomp(slurm, job)[-1]
    mpiexec = shutil.which("mpiexec", path=f"{Path(PY).parent}{os.pathsep}{ENV['PATH']}")
    assert mpiexec
    again = _run(
        [
            "timeout",
            "-k",
            "5",
            "300",
            mpiexec,
            "-n",
            "2",
            PY,
            "-m",
            "sweep",
            "run",
            str(spec),
            "--out",
            str(out),
            "--quiet",
        ],
        timeout=320,
    )
    assert again.returncode == 0, again.stderr
    history = sweep.load(out, history=True)
    assert len(history) == 16 and history["point_id"].is_unique
    resumed, reference = fom_table(out), fom_table(requeued["out"])
    assert set(resumed.index) <= set(reference.index)
    assert resumed.equals(reference.loc[resumed.index]), "resumed numbers differ from the requeued run's"
