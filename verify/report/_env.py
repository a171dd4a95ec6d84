"""The reproducibility header: what ran, where, with which versions (no timings, no paths of
temporary files), so two runs of the same command differ only in the report's date."""

from __future__ import annotations

import platform
import shlex
import shutil
import subprocess
import sys
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

_ROOT = Path(__file__).resolve().parents[2]


def _git(*args: str, cwd: Path = _ROOT) -> str | None:
    if shutil.which("git") is None or (cwd == _ROOT and not (_ROOT / ".git").exists()):
        return None
    try:
        out = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=20, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def _tool_version(cmd: Sequence[str]) -> str | None:
    if shutil.which(cmd[0]) is None:
        return None
    try:
        out = subprocess.run(list(cmd), capture_output=True, text=True, timeout=20, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    text = (out.stdout + out.stderr).strip().splitlines()
    return text[0].strip() if text else None


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def dependencies() -> dict[str, str]:
    """Every distribution installed in this environment, by normalised name, sorted."""
    out: dict[str, str] = {}
    for dist in metadata.distributions():
        name = dist.metadata["Name"]
        if name:
            out[name.lower().replace("_", "-")] = dist.version
    return dict(sorted(out.items()))


def environment(command: Sequence[str]) -> dict[str, Any]:
    """The header's machine part: taskvet version and commit, Python, OS, tools, packages."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain", "--untracked-files=no")
    return {
        "command": list(command),
        "command_line": shlex.join(command),
        "working_directory": Path.cwd().resolve().as_posix(),
        "taskvet": {
            "version": _version("taskvet") or "unknown",
            "commit": commit,
            "dirty": None if status is None else bool(status),
        },
        "python": {
            "version": platform.python_version(),
            "implementation": platform.python_implementation(),
            "executable": sys.executable,
        },
        "os": {
            "system": platform.system(),
            "release": platform.release(),
            "machine": platform.machine(),
            "platform": platform.platform(),
        },
        "tools": {"dot": _tool_version(["dot", "-V"])},
        "dependencies": dependencies(),
    }


def spec_version(file: str) -> dict[str, Any] | None:
    """Where the spec lives in a git repository: its root, its path there, the commit of HEAD
    and whether the file differs from it; None outside a repository."""
    folder = Path(file).resolve().parent
    if not folder.is_dir():
        return None
    root = _git("rev-parse", "--show-toplevel", cwd=folder)
    commit = _git("rev-parse", "HEAD", cwd=folder)
    if not root or not commit:
        return None
    top = Path(root).resolve()
    path = Path(file).resolve().relative_to(top).as_posix()
    status = _git("status", "--porcelain", "--", path, cwd=top)
    tracked = _git("ls-files", "--error-unmatch", "--", path, cwd=top)
    return {"root": Path(root).resolve().as_posix(), "path": path, "commit": commit,
            "tracked": tracked is not None, "dirty": bool(status)}
