"""The win64 binaries of the native FMUs (components/fmi/win64.py).

Every FMU in fmus/native/ carries binaries/win64/<id>.dll, cross-compiled with
mingw-w64 from its own sources/.  Checked here: the DLL imports Windows system
DLLs only and exports the same FMI functions as the linux64 binary; it is what
the FMU's sources give; and our C host, built for Windows too, runs it under
wine to the linux64 binary's outputs over 1000 steps.

The outputs are not bit-identical: mingw-w64's libm (sin, cos, exp, log, pow
from libmingwex; atan, cosh, sinh, tanh from msvcrt) differs from glibc's by
an ulp here and there, from the first step on (the modal constants).  The
bound is 1e-12 of each output's range, and never less than 1e-12 absolute.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from c_host import build_host
from conftest import FMU_DIR, fmu_file
from fmpy.validation import validate_fmu
from test_foreign_host import Unzipped

from components.fmi.build import BuildError
from components.fmi.win64 import add_win64_binary, compile_win64

N = 1000
H = 1e-3
TOL = 1e-12
OBJDUMP = "x86_64-w64-mingw32-objdump"
# what every Windows has; anything else would have to ship beside the DLL
SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll", "ucrtbase.dll", "user32.dll", "advapi32.dll"}


@pytest.fixture(scope="module")
def native_fmus() -> list[Path]:
    fmu_file("FlexibleLinkPlant")  # builds every FMU when stale, the native ones included
    found = sorted((FMU_DIR / "native").glob("*.fmu"))
    assert found, "no native FMU built"
    return found


def _tool(name: str) -> str:
    path = shutil.which(name) or (f"/usr/lib/wine/{name}" if Path(f"/usr/lib/wine/{name}").is_file() else None)
    assert path, f"{name} not found: run `make tools`"
    return path


def _imports_exports(dll: Path) -> tuple[list[str], set[str]]:
    out = subprocess.run([_tool(OBJDUMP), "-p", str(dll)], capture_output=True, text=True, check=True).stdout
    imports = re.findall(r"^\s*DLL Name: (\S+)", out, re.M)
    exports = set(re.findall(r"^\s*\[\s*\d+\] (fmi2\w+)$", out, re.M))
    return imports, exports


def _linux_exports(so: Path) -> set[str]:
    out = subprocess.run(["nm", "-D", "--defined-only", str(so)], capture_output=True, text=True, check=True).stdout
    return set(re.findall(r" T (fmi2\w+)$", out, re.M))


def test_win64_dll_imports_system_dlls_only(native_fmus, tmp_path):
    for fmu in native_fmus:
        f = Unzipped(fmu, tmp_path, fmu.stem)
        dll = f.dir / "binaries" / "win64" / f"{f.id}.dll"
        assert dll.is_file(), f"{fmu} has no {dll.relative_to(f.dir)}"
        imports, exports = _imports_exports(dll)
        print(f"{fmu.name} binaries/win64/{f.id}.dll imports: {', '.join(imports)}; exports {len(exports)} fmi2*")
        assert imports and {i.lower() for i in imports} <= SYSTEM_DLLS, imports
        assert not [i for i in imports if re.match(r"(?i)lib(gcc|winpthread|stdc)", i)], imports
        assert exports == _linux_exports(f.dir / "binaries" / "linux64" / f"{f.id}.so")
        assert validate_fmu(str(fmu)) == [], fmu


def test_win64_dll_is_what_the_sources_give(native_fmus, tmp_path):
    """Rebuilt from the FMU's sources/ alone, in another directory: the same bytes as shipped."""
    fmu = native_fmus[0]
    with zipfile.ZipFile(fmu) as zf:
        name = next(n for n in zf.namelist() if n.startswith("binaries/win64/"))
        shipped = zf.read(name)
    dll = Path(name).name  # the export table names the DLL's own file
    assert compile_win64(fmu, tmp_path / "again" / dll).read_bytes() == shipped


def test_fmu_without_declared_sources_is_refused(tmp_path):
    fmu = tmp_path / "Trajectory.fmu"
    shutil.copyfile(fmu_file("Trajectory"), fmu)  # a Python FMU: no <SourceFiles>
    with pytest.raises(BuildError, match=r"Trajectory.fmu: declares no source files"):
        add_win64_binary(fmu)


@pytest.fixture(scope="module")
def wine(tmp_path_factory):
    """A Windows host under wine: (command prefix, environment).  The wine
    prefix (a few seconds to create) is kept in the user's cache, outside the
    checkout: it links z: to /, and setuptools' package search (pip install -e)
    would follow that link through the whole file system.  Its wineserver exits
    by itself when idle."""
    prefix = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "slfm" / "wine" / "prefix"
    prefix.parent.mkdir(parents=True, exist_ok=True)
    env = {"PATH": "/usr/bin:/bin", "HOME": str(prefix.parent), "WINEPREFIX": str(prefix), "WINEDEBUG": "-all",
           "WINEDLLOVERRIDES": "mscoree,mshtml="}  # no Mono/Gecko installer prompts
    exe = build_host(tmp_path_factory.mktemp("winhost") / "host.exe", windows=True)
    return [_tool("wine"), str(exe)], env


def _steps(f: Unzipped) -> list[float]:
    """N steps of 1 ms; for a block without inputs (Trajectory: nothing moves in the first
    second), also N steps spanning its default experiment."""
    if any(v.causality == "input" and v.type == "Real" for v in f.md.modelVariables):
        return [H]
    d = f.md.defaultExperiment
    whole = float(d.stopTime) / N if d is not None and d.stopTime else H
    return [H] if whole == H else [H, whole]


def _script(fmus: list[Unzipped], h: float, windows: bool, csv: Path) -> str:
    """All FMUs side by side (not connected): every Real input driven by its own triangle
    wave from its start value, every Real output recorded."""
    path = (lambda p: "Z:" + str(p)) if windows else str  # wine's drive Z: is /
    lines = []
    for f in fmus:
        lines.append(f"fmu {f.id} {path(f.dir)} {f.id} {f.md.guid}")
        inputs = [v for v in f.md.modelVariables if v.causality == "input" and v.type == "Real"]
        for j, v in enumerate(inputs):
            start = float(v.start or 0.0)
            amp = 0.5 * abs(start) if start else 1.0
            lines.append(f"wave {f.id} {v.valueReference} {start!r} {amp!r} {0.25 + 0.1 * j!r}")
        lines += [f"record {f.id} {f.vr(name)}" for name in f.outputs()]
    lines.append(f"run {h!r} {N} {path(csv)}")
    return "\n".join(lines) + "\n"


def _run(cmd: list[str], script: Path, env: dict, cwd: Path):
    r = subprocess.run([*cmd, str(script)], capture_output=True, text=True, env=env, cwd=cwd, timeout=300,
                       check=False)
    statuses = [line.split() for line in r.stdout.splitlines() if line.startswith("status")]
    assert r.returncode == 0 and statuses and all(s[-1] == "0" for s in statuses), \
        f"exit {r.returncode}\n{r.stdout}\n{r.stderr[-3000:]}"


def test_win64_under_wine_matches_linux64(native_fmus, wine, tmp_path):
    """One linux64 and one win64 host process per step size, every native FMU in each."""
    host = build_host(tmp_path / "host")
    fmus = [Unzipped(fmu, tmp_path, fmu.stem) for fmu in native_fmus]
    for h in sorted({h for f in fmus for h in _steps(f)}):
        group = [f for f in fmus if h in _steps(f)]
        lin_csv, win_csv = tmp_path / "linux.csv", tmp_path / "win64.csv"
        (tmp_path / "linux.txt").write_text(_script(group, h, False, lin_csv))
        _run([str(host)], tmp_path / "linux.txt", {"PATH": "/usr/bin:/bin"}, tmp_path)
        (tmp_path / "win64.txt").write_text(_script(group, h, True, win_csv))
        _run(wine[0], tmp_path / "win64.txt", wine[1], tmp_path)
        lin = np.loadtxt(lin_csv, delimiter=",", ndmin=2)
        win = np.loadtxt(win_csv, delimiter=",", ndmin=2)
        assert lin.shape == win.shape == (N, 1 + sum(len(f.outputs()) for f in group))
        assert np.array_equal(lin[:, 0], win[:, 0])
        col = 1
        for f in group:
            outputs = f.outputs()
            a, b = lin[:, col:col + len(outputs)], win[:, col:col + len(outputs)]
            col += len(outputs)
            diff = np.max(np.abs(b - a), axis=0)
            scale = np.maximum(1.0, np.max(np.abs(a), axis=0))
            moving = int(np.sum(np.ptp(a, axis=0) > 0))
            print(f"{f.id}: win64 under wine vs linux64, {N} steps of {h * 1e3:g} ms, {len(outputs)} outputs "
                  f"({moving} not constant): max |diff| {diff.max():.3g} ({outputs[int(np.argmax(diff))]}), "
                  f"max |diff|/range {np.max(diff / scale):.3g}; {int(np.sum(a != b))} of {a.size} differ")
            assert np.all(diff <= TOL * scale), (f.id, h, dict(zip(outputs, diff)))


def test_fmi3_fmus_carry_their_windows_binary_where_fmi3_hosts_look(tmp_path):
    """FMI 3.0 names platforms by tuple: binaries/x86_64-windows/, not FMI 2.0's binaries/win64/."""
    fmi3 = sorted((FMU_DIR / "native3").glob("*.fmu"))
    assert fmi3, "no FMI 3.0 native FMU built"
    for fmu in fmi3:
        with zipfile.ZipFile(fmu) as zf:
            names = zf.namelist()
        assert f"binaries/x86_64-windows/{fmu.stem}.dll" in names, (fmu.name, names)
        assert not any(n.startswith("binaries/win64/") for n in names), fmu.name
        with zipfile.ZipFile(fmu) as zf:
            dll = zf.read(f"binaries/x86_64-windows/{fmu.stem}.dll")
        path = tmp_path / f"{fmu.stem}.dll"
        path.write_bytes(dll)
        imports, _ = _imports_exports(path)
        assert {i.lower() for i in imports} <= SYSTEM_DLLS, (fmu.name, imports)
