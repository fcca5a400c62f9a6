"""Another machine's file system for one process: a mount namespace (``unshare -m``, as root)
in which the build's Python paths are hidden or moved (tests/test_relocation.py, test_fmi_sim.py)."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

needs_namespaces = pytest.mark.skipif(os.geteuid() != 0 or shutil.which("unshare") is None,
                                      reason="needs root and unshare(1) for mount namespaces")

VENV = Path(sys.prefix)  # the build's venv: the FMUs' slfm_python.txt names it
BASE = Path(sys.base_prefix)
SITE = Path(next(p for p in sys.path if p.startswith(str(VENV)) and p.endswith("site-packages")))


def moved_python(root: Path) -> dict[str, Path]:
    """Mount points for "Python installed elsewhere": the base installation at
    root/python and the venv at root/env, with a pyvenv.cfg (root/pyvenv.cfg,
    mounted over the venv's) naming the moved installation; ``binds`` mounts all three."""
    paths = {"python": root / "python", "env": root / "env", "cfg": root / "pyvenv.cfg"}
    paths["python"].mkdir()
    paths["env"].mkdir()
    paths["cfg"].write_text((VENV / "pyvenv.cfg").read_text().replace(str(BASE), str(paths["python"])))
    paths["binds"] = [(BASE, paths["python"]), (VENV, paths["env"]), (paths["cfg"], paths["env"] / "pyvenv.cfg")]
    return paths


def namespace(argv: list[str], env: dict, hide=(), binds=(), cwd=None) -> subprocess.CompletedProcess:
    """Run argv with each (src, dst) of ``binds`` mounted, then the directories in ``hide`` emptied."""
    lines = ["set -e"]
    lines += [f"mount --bind '{src}' '{dst}'" for src, dst in binds]
    lines += [f"mount -t tmpfs slfm-hidden '{p}'" for p in hide]
    lines.append('exec "$@"')
    return subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", "\n".join(lines),
                           "sh", *argv], capture_output=True, text=True, env=env, cwd=cwd, timeout=300,
                          check=False)
