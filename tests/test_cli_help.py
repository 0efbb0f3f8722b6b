"""Help and defaults of the command lines (``python -m solver``, ``sweep``, ``verify``): every
argument has help text, no arguments print the usage, ``--version``, the case names in
``verify report --help``."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

import solver
from solver import cli as solver_cli
from sweep import cli as sweep_cli
from verify import cli as verify_cli
from verify.cases import NAMES

ROOT = Path(__file__).resolve().parents[1]


def run(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT)
    return subprocess.run([sys.executable, "-m", *args], env=env, capture_output=True, text=True, timeout=120)


def _actions(parser: argparse.ArgumentParser, where: str):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _actions(sub, f"{where} {name}")
        elif not isinstance(action, argparse._HelpAction):
            yield where, action


@pytest.mark.parametrize("module", [solver_cli, sweep_cli, verify_cli], ids=["solver", "sweep", "verify"])
def test_every_argument_has_help(module):
    missing = [
        f"{where} {'/'.join(a.option_strings) or a.dest}"
        for where, a in _actions(module._parser(), f"python -m {module.__name__.split('.')[0]}")
        if not (a.help and a.help.strip()) and a.help != argparse.SUPPRESS
    ]
    assert not missing, missing


@pytest.mark.parametrize("prog", ["solver", "sweep"])
def test_no_arguments_print_the_usage(prog):
    proc = run(prog)
    assert proc.returncode == 2
    assert proc.stderr.startswith(f"usage: python -m {prog}") and "Traceback" not in proc.stderr
    assert "run" in proc.stderr  # the subcommands are listed


@pytest.mark.parametrize("prog", ["solver", "sweep"])
def test_version(prog):
    proc = run(prog, "--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"python -m {prog} {solver.__version__}"


def test_verify_only_lists_the_cases():
    text = " ".join(run("verify", "report", "-h").stdout.split())
    assert all(name in text for name in NAMES)


def test_readme_example_outputs_are_ignored():
    names = ["results.h5", "run.h5", "charts/x.png", "vq/index.html", "run.vtkhdf", "deposit.vtkhdf"]
    proc = subprocess.run(
        ["git", "check-ignore", *names], cwd=ROOT, capture_output=True, text=True, timeout=30
    )
    if proc.returncode == 128:
        pytest.skip("not a git checkout")
    assert proc.stdout.split() == names


def test_readme_slurm_example_of_the_paper_study_is_accepted():
    readme = (ROOT / "README.md").read_text()
    start = readme.index("python -m sweep submit examples/paper-sweep.toml")
    command = readme[start : readme.index("```", start)].replace("\\\n", " ").split()
    assert "--nodes" in command and command[command.index("--nodes") + 1] == "1"
    args = [a for a in command[3:] if a not in ("[--dry-run]", "[--requeue]")]
    args[args.index("--out") + 1] = "/tmp/paper-readme-example.h5"
    proc = run("sweep", *args, "--dry-run")
    assert proc.returncode == 0, proc.stderr
    assert "#SBATCH --nodes=1" in proc.stdout
