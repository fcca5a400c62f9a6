"""Building tests/c/host.c, our C stand-in for a tool, for linux64 and for win64."""
from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

SOURCE = Path(__file__).parent / "c" / "host.c"
# -ffp-contract=off: the PD law and the input waves must round exactly as Python's do
_FLAGS = ["-O2", "-Wall", "-Wextra", "-Wno-unused-parameter", "-Wno-format-truncation", "-ffp-contract=off"]


def fmi_headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "c-code"


def build_host(exe: Path, windows: bool = False) -> Path:
    """Compile the host into ``exe``; for Windows with mingw-w64, statically
    linked (it runs under wine with no DLL beside it) and with mingw's own
    printf/scanf, which print the 17 digits the comparison needs."""
    if windows:
        cc = shutil.which("x86_64-w64-mingw32-gcc")
        extra = ["-D__USE_MINGW_ANSI_STDIO=1", "-static"]
        libs: list[str] = []
    else:
        cc = shutil.which("cc") or shutil.which("gcc")
        extra, libs = [], ["-ldl"]
    if cc is None:
        raise RuntimeError("no C compiler for the test host" + (" (mingw-w64: run `make tools`)" if windows else ""))
    cmd = [cc, *_FLAGS, *extra, f"-I{fmi_headers()}", str(SOURCE), "-o", str(exe), *libs]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0 or "warning" in r.stderr:
        raise RuntimeError(f"building the test host failed:\n{' '.join(cmd)}\n{r.stderr}")
    return exe
