"""Where a result came from: package version, git commit, library versions, host."""

from __future__ import annotations

import datetime
import importlib
import platform
import socket
import subprocess
import sys
from pathlib import Path

#: the libraries whose versions a result records (each under its own name)
LIBRARIES = ("numpy", "numba", "h5py", "mpi4py")


def git_commit() -> str:
    """The commit of the source tree (with '+dirty' if it has changes), or 'unknown'."""
    root = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
        return sha + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def library_versions() -> dict[str, str]:
    """Versions of :data:`LIBRARIES`, each imported only now; one not installed is left out.

    ``mpi_library`` (the first line of the MPI library's own version string) is added only
    where this process has already imported ``mpi4py.MPI`` (a sweep has): importing it
    would initialise MPI, which a plain solver run must not do.
    """
    out: dict[str, str] = {}
    for name in LIBRARIES:
        try:
            out[name] = str(importlib.import_module(name).__version__)
        except ImportError:
            continue
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None:
        out["mpi_library"] = mpi.Get_library_version().splitlines()[0].strip()
    return out


#: modules that cannot change a result (command line, files, benchmarks, this one)
_NOT_PHYSICS = frozenset(
    {
        "cli.py",
        "io.py",
        "bench.py",
        "bench_kernels.py",
        "progress.py",
        "provenance.py",
        "vtk.py",
        "__main__.py",
    }
)


def source_fingerprint() -> str:
    """A hash of the solver's Python sources that make its results: results made by the same
    code carry the same fingerprint (unlike the git commit, it ignores changes elsewhere and
    in the modules of ``_NOT_PHYSICS``; the scene itself, presets included, is stored
    resolved beside every result)."""
    import hashlib

    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*")):
        if path.suffix == ".py" and "__pycache__" not in path.parts and path.name not in _NOT_PHYSICS:
            digest.update(str(path.relative_to(root)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def provenance() -> dict[str, str]:
    from . import __version__

    return {
        "package": "solver",
        "package_version": __version__,
        "git_commit": git_commit(),
        "python": platform.python_version(),
        **library_versions(),
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
