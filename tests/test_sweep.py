"""The sweep service, for real: mpiexec -n 2 in subprocesses (with timeouts), real HDF5 files."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from sweep_common import ENV, SMALL

import sweep
from sweep.grid import SweepError, load_sweep, parse_sweep
from sweep.mpi import launch_problem

SEARCH = f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"
MPIEXEC = shutil.which("mpiexec", path=SEARCH)


# points of a few tenths of a second, so a launch can be killed half-way
SLOW = (
    SMALL.replace('"particles.count" = 40', '"particles.count" = 120')
    .replace('"particles.sphere_radius" = 0.4', '"particles.sphere_radius" = 0.55')
    .replace("duration = 0.04", "duration = 0.15")
)


def write(tmp_path: Path, text: str = SMALL, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def launch(args: list[str], ranks: int = 2, timeout: int = 180, env: dict | None = None, wait: bool = True):
    cmd = ["timeout", "-k", "5", str(timeout)]
    if ranks:
        assert MPIEXEC, "mpiexec not found (install the mpich extra)"
        cmd += [MPIEXEC, "-n", str(ranks)]
    cmd += [sys.executable, "-m", "sweep", *args]
    if not wait:  # in its own process group, so the whole launch can be signalled
        return subprocess.Popen(
            cmd,
            env=env or ENV,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
    return subprocess.run(cmd, env=env or ENV, capture_output=True, text=True, timeout=timeout + 10)


def kill_job(proc: subprocess.Popen, sig: int) -> None:
    """Signal every process of a launch (hydra's proxies leave the process group)."""
    os.killpg(proc.pid, sig)
    subprocess.run(
        ["pkill", f"-{int(sig)}", "-f", "-e", "python -m sweep run .*sweep.toml"],
        check=False,
        capture_output=True,
    )
    if sig == signal.SIGKILL:
        proc.wait(timeout=30)
        deadline = time.time() + 30
        while (
            time.time() < deadline
            and subprocess.run(
                ["pgrep", "-f", "python -m sweep run .*sweep.toml"], capture_output=True
            ).returncode
            == 0
        ):
            time.sleep(0.1)


def table(path: Path) -> pd.DataFrame:
    frame = sweep.load(path)
    # what legitimately differs between runs: who computed a point, when, where its
    # positions landed in the file
    drop = ["rank", "host", "finished", "wall_time_s", "attempts", "message", "positions_offset"]
    return frame.drop(columns=drop).sort_values("point_id").reset_index(drop=True)


@pytest.fixture(scope="module")
def slow_reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("slow")
    spec = write(tmp, SLOW)
    proc = launch(["run", str(spec), "--out", str(tmp / "ref.h5"), "--quiet"])
    assert proc.returncode == 0, proc.stderr
    return table(tmp / "ref.h5")


@pytest.fixture(scope="module")
def two_rank_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("two")
    spec = write(tmp)
    proc = launch(["run", str(spec), "--out", str(tmp / "r.h5")])
    return tmp, spec, proc


def test_two_rank_sweep_end_to_end(two_rank_run):
    tmp, spec, proc = two_rank_run
    assert proc.returncode == 0, proc.stderr
    frame = sweep.load(tmp / "r.h5")
    assert len(frame) == 12 and (frame["status"] == "done").all()
    assert set(frame["rank"]) == {0, 1}  # the writing rank computes too
    with h5py.File(tmp / "r.h5", "r") as f:
        assert f.attrs["sweep_toml"] == spec.read_text()
        assert f["positions"].shape == (12 * 40, 3)
        run = json.loads(f["runs"][0])
        assert run["mpi_size"] == 2 and run["outcome"] == "completed" and run["numba"]
        assert run["code_version"] and "git" not in run["code_version"]
    assert sweep.positions(tmp / "r.h5", frame["point_id"][0]).shape == (40, 3)
    # figures of merit recomputable from the stored positions
    from solver.fom import figures_of_merit

    pos = sweep.positions(tmp / "r.h5", frame["point_id"][0])
    again = figures_of_merit(pos, np.ones(len(pos)), 2.0, 40, int(frame["fom_removed"][0]))
    assert again["mean_x"] == pytest.approx(frame["fom_mean_x"][0])


def test_figures_change_along_the_restitution_axis(two_rank_run):
    tmp, _, _ = two_rank_run
    frame = sweep.load(tmp / "r.h5")
    at_zero = frame[frame["E_x"] == 0.0]
    by_law = at_zero.groupby("restitution_law")["fom_mean_x"].mean()
    # e = 0.8 sends the droplet back much farther than e_min = 0.2 of the reference law
    assert abs(by_law["constant"] - by_law["velocity"]) > 0.05


def test_one_rank_and_two_ranks_give_identical_numbers(two_rank_run):
    tmp, spec, _ = two_rank_run
    proc = launch(["run", str(spec), "--out", str(tmp / "one.h5")], ranks=0)
    assert proc.returncode == 0, proc.stderr
    pd.testing.assert_frame_equal(table(tmp / "r.h5").drop(columns=[]), table(tmp / "one.h5"))


def test_table_and_csv(two_rank_run):
    tmp, _, _ = two_rank_run
    proc = subprocess.run(
        [sys.executable, "-m", "sweep", "table", str(tmp / "r.h5"), "--csv"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert proc.returncode == 0
    lines = proc.stdout.strip().splitlines()  # one row per grid point: mean and SE of each figure
    assert len(lines) == 7 and "fom_deposition_fraction_se" in lines[0] and "E_x" in lines[0]
    proc = subprocess.run(
        [sys.executable, "-m", "sweep", "table", str(tmp / "r.h5"), "--csv", "--replicas"],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 13 and "fom_deposition_fraction" in lines[0] and "E_x" in lines[0]
    proc = subprocess.run(
        [sys.executable, "-m", "sweep", "table", str(tmp / "r.h5")],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=60,
    )
    assert proc.returncode == 0 and "12 done" in proc.stdout and "±" in proc.stdout
    assert max(len(line) for line in proc.stdout.splitlines()) <= 100


def test_plot_writes_charts(two_rank_run, tmp_path):
    tmp, _, _ = two_rank_run
    proc = subprocess.run(
        [sys.executable, "-m", "sweep", "plot", str(tmp / "r.h5"), "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("figures_of_merit.png", "deposits.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_resume_skips_finished_points(two_rank_run):
    tmp, spec, _ = two_rank_run
    before = sweep.load(tmp / "r.h5", history=True)
    proc = launch(["run", str(spec), "--out", str(tmp / "r.h5")])
    assert proc.returncode == 0, proc.stderr
    after = sweep.load(tmp / "r.h5", history=True)
    assert len(after) == len(before)


def test_mis_launch_is_refused_before_anything_is_written(tmp_path):
    spec = write(tmp_path)
    env = {**ENV, "SLURM_NTASKS": "2", "SLURM_STEP_NUM_TASKS": "2", "SLURM_PROCID": "1"}
    proc = launch(["run", str(spec), "--out", str(tmp_path / "x.h5")], ranks=0, env=env)
    assert proc.returncode == 2
    assert "mis-launched" in proc.stderr and "--mpi=pmi2" in proc.stderr
    assert not (tmp_path / "x.h5").exists() and not (tmp_path / "x.h5.lock").exists()
    assert launch_problem(2, 0, {"SLURM_NTASKS": "2"}) is None
    assert launch_problem(1, 0, {"PMI_SIZE": "4"}) is not None


def test_killed_sweep_resumes_to_the_same_table(tmp_path, slow_reference):
    spec = write(tmp_path, SLOW)
    out = tmp_path / "k.h5"
    proc = launch(["run", str(spec), "--out", str(out)], wait=False)
    # kill -9 the whole launch once a few rows are in
    deadline = time.time() + 120
    rows = 0
    while time.time() < deadline:
        time.sleep(0.2)
        try:
            with h5py.File(out, "r", locking=False) as f:
                rows = f["results"].shape[0]
        except (OSError, KeyError):
            continue
        if rows >= 3:
            break
    kill_job(proc, signal.SIGKILL)  # kill -9 of the whole job: mpiexec and both ranks
    assert rows >= 3
    partial = sweep.load(out)  # readable, with every finished point
    assert 3 <= len(partial) < 12
    assert (tmp_path / "k.h5.lock").exists()  # left behind, stale: the next run takes it over
    done = launch(["run", str(spec), "--out", str(out)])
    assert done.returncode == 0, done.stderr
    pd.testing.assert_frame_equal(slow_reference, table(out))


def test_failing_point_is_recorded_and_the_rest_complete(tmp_path):
    grid = "[grid]\nE = [0, 1000, 10000]\nrestitution = [0.8, {e0 = 0.5, e_min = 0.2, v_star = 10}]"
    # the middle point cannot take a step: its first one is already below dt_min
    text = SMALL.replace(
        grid,
        '[[points]]\nE = 1000\n[[points]]\nE = 10\n"integrator.dt_max" = 0.5\n"integrator.dt0" = 0.5\n'
        '"integrator.dt_min" = 0.4\n[[points]]\nE = 0\n',
    )
    spec = write(tmp_path, text)
    proc = launch(["run", str(spec), "--out", str(tmp_path / "f.h5")])
    assert proc.returncode == 1, proc.stderr
    frame = sweep.load(tmp_path / "f.h5")
    assert len(frame) == 6
    failed = frame[frame["status"] == "failed"]
    assert len(failed) == 2 and all("t = " in m for m in failed["message"])
    assert (frame[frame["status"] != "failed"]["status"] == "done").all()


def test_poison_point_is_marked_failed_after_two_kills(tmp_path):
    spec = write(tmp_path)
    out = tmp_path / "p.h5"
    points = load_sweep(spec).points
    env = {**ENV, "SWEEP_KILL_POINT": points[5].id}
    for _ in range(2):
        proc = launch(["run", str(spec), "--out", str(out)], env=env)
        assert proc.returncode != 0
    proc = launch(["run", str(spec), "--out", str(out)], env=env)
    assert proc.returncode == 1, proc.stderr
    frame = sweep.load(out).set_index("point_id")
    assert frame.loc[points[5].id, "status"] == "failed"
    assert "killed its process 2 times" in frame.loc[points[5].id, "message"]
    assert (frame.drop(index=points[5].id)["status"] == "done").all() and len(frame) == 12


def test_fingerprint_refusal_and_force(tmp_path, two_rank_run):
    ref_tmp, _, _ = two_rank_run
    out = tmp_path / "r.h5"
    shutil.copy(ref_tmp / "r.h5", out)
    changed = write(tmp_path, SMALL.replace("E = [0, 1000, 10000]", "E = [0, 1000, 5000]"))
    proc = launch(["run", str(changed), "--out", str(out)], ranks=0)
    assert proc.returncode == 2 and "different sweep definition" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    # another solver version wrote it: refused too, unless --force
    with h5py.File(out, "a") as f:
        f.attrs["code_version"] = "0.0.1+0000000"
    same = write(tmp_path, SMALL, "same.toml")
    proc = launch(["run", str(same), "--out", str(out)], ranks=0)
    assert proc.returncode == 2 and "written by solver 0.0.1" in proc.stderr
    proc = launch(["run", str(same), "--out", str(out), "--force"], ranks=0)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize("file_locking", ["TRUE", "FALSE"])
def test_concurrent_writer_is_refused(tmp_path, file_locking):
    spec = write(tmp_path)
    out = tmp_path / "c.h5"
    holder = subprocess.Popen(["sleep", "60"])
    try:
        (tmp_path / "c.h5.lock").write_text(
            json.dumps({"host": os.uname().nodename, "pid": holder.pid, "job_id": "", "time": time.time()})
        )
        env = {**ENV, "HDF5_USE_FILE_LOCKING": file_locking}
        proc = launch(["run", str(spec), "--out", str(out)], ranks=0, env=env)
        assert proc.returncode == 2 and "in use" in proc.stderr and str(holder.pid) in proc.stderr
        assert not out.exists()
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale and is taken over
    proc = launch(
        ["run", str(spec), "--out", str(out)], ranks=0, env={**ENV, "HDF5_USE_FILE_LOCKING": file_locking}
    )
    assert proc.returncode == 0, proc.stderr
    assert not (tmp_path / "c.h5.lock").exists()


def test_two_live_sweeps_on_one_file(tmp_path):
    spec = write(tmp_path, SLOW.replace("duration = 0.15", "duration = 0.6"))
    out = tmp_path / "live.h5"
    first = launch(["run", str(spec), "--out", str(out), "--quiet"], ranks=0, wait=False)
    try:
        deadline = time.time() + 60
        while not (tmp_path / "live.h5.lock").exists() and time.time() < deadline:
            time.sleep(0.1)
        second = launch(
            ["run", str(spec), "--out", str(out)], ranks=0, env={**ENV, "HDF5_USE_FILE_LOCKING": "FALSE"}
        )
        assert second.returncode == 2 and "in use" in second.stderr
    finally:
        first.terminate()
        first.wait(timeout=120)


def test_sigterm_checkpoints_and_the_rerun_completes(tmp_path, slow_reference):
    spec = write(tmp_path, SLOW)
    out = tmp_path / "s.h5"
    proc = launch(["run", str(spec), "--out", str(out), "--quiet"], wait=False)
    deadline = time.time() + 120
    while time.time() < deadline:
        time.sleep(0.2)
        try:
            with h5py.File(out, "r", locking=False) as f:
                if f["results"].shape[0] >= 2:
                    break
        except (OSError, KeyError):
            continue
    os.killpg(proc.pid, signal.SIGTERM)  # as scancel does: every process of the job gets it
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 3, err
    assert "checkpointed" in err
    partial = sweep.load(out)
    assert len(partial) < 12
    again = launch(["run", str(spec), "--out", str(out)])
    assert again.returncode == 0, again.stderr
    history = sweep.load(out, history=True)
    assert len(history) == 12 and history["point_id"].is_unique  # nothing lost, nothing twice
    pd.testing.assert_frame_equal(slow_reference, table(out))


# ---------------------------------------------------------------- invalid sweep files


@pytest.mark.parametrize(
    "text, message",
    [
        ("[sweep]\nbase = 'cluster-impact'\n[grid]\nE = []\n", "non-empty list"),
        ("[sweep]\nbase = 'cluster-impact'\n[grid]\n", "at least one axis"),
        ("[sweep]\nbase = 'cluster-impact'\n[grid]\nfoo = [1]\n", "unknown axis"),
        ("[sweep]\nbase = 'cluster-impact'\n[grid]\n'contact.restitution' = [2.0]\n", "contact.restitution"),
        ("[sweep]\nbase = 'cluster-impact'\n[grid]\nE = ['big']\n", "grid.E"),
        ("[sweep]\nbase = 'cluster-impact'\n[grid]\nrestitution = [1.5]\n", "grid.restitution"),
        ("[sweep]\nbase = 'cluster-impact'\nreplicas = 0\n[grid]\nE = [1]\n", "sweep.replicas"),
        ("[sweep]\nbase = 'no-such-scene'\n[grid]\nE = [1]\n", "sweep.base"),
        (
            "[sweep]\nbase = 'cluster-impact'\n[overrides]\n'contact.friction_dynamic' = 0.9\n"
            "[grid]\nE = [1]\n",
            "friction_dynamic",
        ),
        ("[sweep]\nbase = 'cluster-impact'\nbogus = 1\n[grid]\nE = [1]\n", "sweep.bogus"),
        ("[sweep]\nbase = 'cluster-impact'\n[nonsense]\n", "unknown table"),
        ("[sweep]\nbase = 'cluster-impact'\n", "exactly one of [grid]"),
        ("[sweep\n", "invalid TOML"),
    ],
)
def test_invalid_sweep_files_are_refused(tmp_path, text, message):
    spec = write(tmp_path, text)
    proc = subprocess.run(
        [sys.executable, "-m", "sweep", "run", str(spec), "--out", str(tmp_path / "x.h5")],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=120,
    )
    assert proc.returncode == 2
    assert message in proc.stderr and proc.stderr.startswith("error:")
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.h5").exists()


def test_unplaceable_base_scene_is_refused_before_running(tmp_path):
    text = SMALL.replace(
        '"particles.count" = 40', '"particles.count" = 4000\n"particles.max_attempts" = 2000'
    )
    spec = write(tmp_path, text)
    proc = launch(["run", str(spec), "--out", str(tmp_path / "x.h5")], ranks=0)
    assert proc.returncode == 2 and "random sequential addition" in proc.stderr
    assert not (tmp_path / "x.h5").exists()


def test_point_ids_are_stable_and_depend_on_the_resolved_scene(tmp_path):
    a = load_sweep(write(tmp_path, SMALL, "a.toml"))
    b = load_sweep(write(tmp_path, SMALL.replace("replicas = 2", "replicas = 3"), "b.toml"))
    assert [p.id for p in a.points] == [p.id for p in b.points if p.replica < 2]
    c = load_sweep(write(tmp_path, SMALL.replace("duration = 0.04", "duration = 0.05"), "c.toml"))
    assert not {p.id for p in a.points} & {p.id for p in c.points}
    assert a.fingerprint != b.fingerprint


def test_field_axes_as_magnitudes_or_vectors():
    s = parse_sweep(
        {
            "sweep": {"base": "cluster-impact", "B_direction": [0, 0, 2]},
            "grid": {"E": [5, [0, 3, 0]], "B": [4]},
        }
    )
    assert s.points[0].overrides["field.E"] == [5.0, 0.0, 0.0]
    assert s.points[1].overrides["field.E"] == [0.0, 3.0, 0.0]
    assert s.points[0].overrides["field.B"] == [0.0, 0.0, 4.0]
    with pytest.raises(SweepError, match="seeds"):
        parse_sweep({"sweep": {"base": "cluster-impact"}, "grid": {"seed": [1]}})


def test_batched_flushes_give_the_same_table(tmp_path, two_rank_run):
    ref_tmp, spec, _ = two_rank_run
    out = tmp_path / "b.h5"
    proc = launch(["run", str(spec), "--out", str(out), "--flush-interval", "0.5"])
    assert proc.returncode == 0, proc.stderr
    pd.testing.assert_frame_equal(table(ref_tmp / "r.h5"), table(out))
    with h5py.File(out, "r") as f:
        assert f["attempts"].shape[0] == 12 and f["positions"].shape == (12 * 40, 3)


def test_stop_request_during_start_up_is_not_lost(tmp_path):
    # A SIGUSR1 while the sweep still compiles (before points go out) must checkpoint it.
    spec = write(tmp_path)
    code = (
        "import os, signal, sys\n"
        "import sweep.mpi as m\n"
        "warm = m._warm_up\n"
        "def early(s):\n"
        "    os.kill(os.getpid(), signal.SIGUSR1)\n"
        "    warm(s)\n"
        "m._warm_up = early\n"
        f"sys.exit(m.run_sweep({str(spec)!r}, {str(tmp_path / 'e.h5')!r}, progress=False))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=ENV, timeout=120)
    assert proc.returncode == 3, proc.stderr
    assert "while starting" in proc.stderr
    assert not (tmp_path / "e.h5.lock").exists()
    assert len(sweep.load(tmp_path / "e.h5")) == 0
