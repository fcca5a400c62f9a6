"""Give a built native FMU its Windows binary: ``binaries/win64/<id>.dll``.

The DLL is cross-compiled with mingw-w64 from the FMU's own ``sources/``, as a
tool on Windows would compile them: the source files, include directories and
preprocessor definitions come from the FMU (``sources/buildDescription.xml``,
else the ``<SourceFiles>`` of its CoSimulation element), so this step works for
every native FMU without knowing the block.  ``build_all`` runs it on each FMU
it writes to ``fmus/native/``.

libgcc and winpthreads are linked statically: the DLL imports Windows system
DLLs only (KERNEL32, msvcrt), so nothing has to be shipped beside it.  The PE
timestamp is left out so that the same sources give the same bytes.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

from fmpy import read_model_description
from fmpy.model_description import read_build_description

from components.fmi.packing import BuildError, zip_entry

CROSS_CC = "x86_64-w64-mingw32-gcc"
PLATFORM = "win64"  # FMI 2.0's name of the platform; FMI 3.0 names it by its tuple
PLATFORM_FMI3 = "x86_64-windows"
# -ffp-contract=off as on linux64: no fused multiply-adds, the same rounding on both
FLAGS = ("-shared", "-O2", "-ffp-contract=off", "-static", "-static-libgcc", "-s", "-Wl,--no-insert-timestamp",
         "-Wl,--disable-auto-image-base")  # ld derives an image base from the output path otherwise
# the C standard of a SourceFileSet's language attribute (FMI 3.0 build description)
_STD = {"C89": "-std=c89", "C90": "-std=c90", "C99": "-std=c99", "C11": "-std=c11", "C17": "-std=c17"}
INSTALL_HINT = "run `make tools` (Debian: apt-get install gcc-mingw-w64-x86-64)"


def cross_compiler() -> str:
    cc = shutil.which(CROSS_CC)
    if cc is None:
        raise BuildError(f"{CROSS_CC} not found on PATH: the win64 binaries of the native FMUs are "
                         f"cross-compiled with it; {INSTALL_HINT}")
    return cc


def _build_configuration(fmu: Path):
    """The FMU's own description of its sources: (model identifier, configuration)."""
    try:
        md = read_model_description(str(fmu))
        # the FMI 3.0 file first: it can also carry include directories and definitions
        found = read_build_description(str(fmu)) or md.buildConfigurations
    except Exception as e:  # fmpy raises plain Exceptions for invalid files
        raise BuildError(f"{fmu}: cannot read its build description: {e}") from e
    if md.coSimulation is None:
        raise BuildError(f"{fmu}: no CoSimulation element in modelDescription.xml")
    model_id = md.coSimulation.modelIdentifier
    configs = [c for c in found if c.modelIdentifier in (None, model_id)]
    if not configs or not any(s.sourceFiles for s in configs[0].sourceFileSets):
        raise BuildError(f"{fmu}: declares no source files (<SourceFiles> in <CoSimulation> or "
                         "sources/buildDescription.xml), so there is nothing to compile for win64")
    return model_id, configs[0]


def compile_win64(fmu: Path, out: Path) -> Path:
    """Compile ``fmu``'s sources into ``out`` (a .dll); returns ``out``."""
    cc = cross_compiler()
    model_id, config = _build_configuration(fmu)
    with tempfile.TemporaryDirectory(prefix="slfm_win64_") as td:
        root = Path(td)
        with zipfile.ZipFile(fmu) as zf:
            for name in zf.namelist():
                if name.startswith("sources/") and not name.endswith("/"):
                    zf.extract(name, root)
        src = root / "sources"
        cmd = [cc, *FLAGS]
        for s in config.sourceFileSets:
            if s.language in _STD:
                cmd.append(_STD[s.language])
            cmd += [f"-I{d}" for d in s.includeDirectories]
            cmd += [f"-D{d.name}" + ("" if d.value is None else f"={d.value}") for d in s.preprocessorDefinitions]
        cmd.append("-I.")  # the FMU's own copy of the FMI headers included
        for s in config.sourceFileSets:
            # relative to sources/ (the working directory): no temporary path in __FILE__, same bytes each time
            cmd += list(s.sourceFiles)
        out.parent.mkdir(parents=True, exist_ok=True)
        cmd += ["-o", str(out), "-lm", "-lpthread"]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False, cwd=src)
        if r.returncode != 0:
            raise BuildError(f"{fmu}: cross-compiling {model_id}.dll failed:\n{' '.join(cmd)}\n{r.stderr}")
    return out


def add_win64_binary(fmu: Path) -> Path:
    """Rewrite ``fmu`` with ``binaries/win64/<id>.dll`` added (or replaced); an FMI 3.0 FMU gets
    ``binaries/x86_64-windows/<id>.dll``, where FMI 3.0 hosts look."""
    fmu = Path(fmu)
    model_id, _ = _build_configuration(fmu)
    fmi3 = read_model_description(str(fmu), validate=False).fmiVersion.startswith("3")
    arcname = f"binaries/{PLATFORM_FMI3 if fmi3 else PLATFORM}/{model_id}.dll"
    tmp = fmu.with_name(f".{fmu.stem}.{os.getpid()}.win64.tmp")
    with tempfile.TemporaryDirectory(prefix="slfm_win64_") as td:
        dll = compile_win64(fmu, Path(td) / f"{model_id}.dll").read_bytes()
        with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(tmp, "w") as dst:
            entries = [i for i in src.infolist() if i.filename != arcname]
            # beside the other binaries, so that the zip reads in the usual order
            at = max((k + 1 for k, i in enumerate(entries) if i.filename.startswith("binaries/")), default=1)
            new = zip_entry(arcname)
            for k, info in enumerate(entries):
                if k == at:
                    dst.writestr(new, dll)
                dst.writestr(info, src.read(info))
            if at >= len(entries):
                dst.writestr(new, dll)
    tmp.replace(fmu)
    return fmu
