"""Turn each block into an FMI 2.0 co-simulation FMU: ``fmus/<ModelName>.fmu``.

Layout of a built FMU::

    modelDescription.xml                 from the facade's to_xml()
    binaries/linux64/<Model>.so          our native loader (components/native)
    binaries/linux64/libpythonfmu-export.so   pythonfmu's FMI library
    resources/slavemodule.txt            -> slfm_<Model>_<hash>_slave
    resources/slfm_<Model>_<hash>_slave.py    imports the facade class
    resources/slfm_<Model>_<hash>/       this ``components`` package, renamed
    resources/pythonfmu/                 pythonfmu's Python side
    resources/slfm_python.txt            interpreter paths for non-Python hosts

The package is embedded under a name unique to the model and to the source
hash because every FMU in a process shares one interpreter and one
``sys.modules``: two FMUs (or two versions of one) must never collide.

We write the zip ourselves instead of calling ``pythonfmu.FmuBuilder``: the
builder offers no way to replace the binary, its GUID is random per build, and
its zip carries timestamps; ours is reproducible from the sources.
"""
from __future__ import annotations

import hashlib
import os
import importlib
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import tostring

import pythonfmu

COMPONENTS_DIR = Path(__file__).resolve().parents[1]
NATIVE_DIR = COMPONENTS_DIR / "native"

# ModelName -> module (inside ``components``) that defines the facade class
CATALOG: dict[str, str] = {
    "FlexibleLinkPlant": "plant.fmu",
    "Trajectory": "trajectory.fmu",
    "Impedance": "impedance.fmu",
    "ForceObserver": "observer.fmu",
    "TTARC": "ttarc.fmu",
}

# Small blocks for the orchestrator's tests and benchmark; built on request
# into a directory of the caller's choice, never into fmus/.
TEST_CATALOG: dict[str, str] = {
    "Gain": "testing.blocks",
    "Product": "testing.blocks",
    "UnitDelay": "testing.blocks",
    "Integrator": "testing.blocks",
    "FaultInjector": "testing.blocks",
}

_ZIP_DATE = (2020, 1, 1, 0, 0, 0)


class BuildError(RuntimeError):
    pass


def available_models() -> list[str]:
    return [m for m, mod in CATALOG.items() if (COMPONENTS_DIR / (mod.replace(".", "/") + ".py")).is_file()]


def source_hash() -> str:
    h = hashlib.sha256()
    h.update(pythonfmu.__version__.encode())
    for f in sorted(COMPONENTS_DIR.rglob("*")):
        if f.is_file() and f.suffix in (".py", ".c", ".h") and "__pycache__" not in f.parts:
            h.update(str(f.relative_to(COMPONENTS_DIR)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def _fmi_headers() -> Path:
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    if not (d / "fmi2Functions.h").is_file():
        raise BuildError(f"FMI 2.0 headers not found in {d} (they ship with fmpy)")
    return d


def compile_loader(out: Path) -> Path:
    """Compile the native loader with the system C compiler."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise BuildError("no C compiler (cc/gcc) on PATH: the FMU loader is compiled at build time")
    out.parent.mkdir(parents=True, exist_ok=True)
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", "-Wno-unused-parameter",
           f"-I{_fmi_headers()}", str(NATIVE_DIR / "loader.c"), str(NATIVE_DIR / "python_boot.c"),
           "-o", str(out), "-ldl", "-lpthread"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"compiling the loader failed:\n{' '.join(cmd)}\n{r.stderr}")
    return out


def _python_paths() -> str:
    """libpython, PYTHONHOME and site-packages of the interpreter running the build."""
    libdir = sysconfig.get_config_var("LIBDIR")
    ldlib = sysconfig.get_config_var("INSTSONAME") or sysconfig.get_config_var("LDLIBRARY")
    lib = Path(libdir) / ldlib
    if not lib.is_file():
        lib = Path(libdir) / sysconfig.get_config_var("LDLIBRARY")
    paths = [sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]]
    lines = [str(lib), sys.base_prefix] + list(dict.fromkeys(paths))
    return "\n".join(lines) + "\n"


def _model_description(model: str, module: str, guid: str) -> bytes:
    mod = importlib.import_module(f"components.{module}")
    cls = getattr(mod, model)
    instance = cls(instance_name="build", resources=None)
    xml = instance.to_xml()
    xml.set("guid", "{" + guid + "}")
    return parseString(tostring(xml, "UTF-8")).toprettyxml(encoding="UTF-8")


def _slave_source(model: str, pkg: str, module: str) -> str:
    # pythonfmu re-executes this file with the module's dict as globals on
    # every fmi2Instantiate and then drops one reference too many to that dict
    # (Py_DECREF of the borrowed PyModule_GetDict result in its findClass).
    # Each execution therefore takes one reference back, so a second instance
    # in the same process does not find the dict freed under it.
    return (f"# generated by slfm build: the facade of {model}\n"
            f"from {pkg}.fmi.base import hold_reference\n"
            f"from {pkg}.{module} import {model}  # noqa: F401\n"
            "hold_reference(globals())\n")


def _add(zf: zipfile.ZipFile, arcname: str, data: bytes) -> None:
    info = zipfile.ZipInfo(arcname, date_time=_ZIP_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    zf.writestr(info, data)


def build_fmu(model: str, dest_dir: Path, loader: Path, digest: str | None = None,
              catalog: dict[str, str] | None = None) -> Path:
    catalog = CATALOG if catalog is None else catalog
    if model not in catalog:
        raise BuildError(f"unknown model {model!r}; known: {', '.join(catalog)}")
    module = catalog[model]
    digest = digest or source_hash()
    pkg = f"slfm_{model}_{digest[:10]}"
    slave = f"{pkg}_slave"
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"slfm:{model}:{digest}"))
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / f"{model}.fmu"
    tmp = target.with_name(f".{model}.{os.getpid()}.tmp")  # concurrent builds never share a file
    pyfmu_dir = Path(pythonfmu.__file__).parent
    with zipfile.ZipFile(tmp, "w") as zf:
        _add(zf, "modelDescription.xml", _model_description(model, module, guid))
        _add(zf, f"binaries/linux64/{model}.so", loader.read_bytes())
        _add(zf, "binaries/linux64/libpythonfmu-export.so",
             (pyfmu_dir / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so").read_bytes())
        _add(zf, "resources/slavemodule.txt", slave.encode())
        _add(zf, f"resources/{slave}.py",
             _slave_source(model, pkg, module).encode())
        _add(zf, "resources/slfm_python.txt", _python_paths().encode())
        for f in sorted(COMPONENTS_DIR.rglob("*.py")):
            if "__pycache__" in f.parts:
                continue
            _add(zf, f"resources/{pkg}/{f.relative_to(COMPONENTS_DIR).as_posix()}", f.read_bytes())
        for f in sorted(pyfmu_dir.glob("*.py")):
            _add(zf, f"resources/pythonfmu/{f.name}", f.read_bytes())
    tmp.replace(target)
    return target


def build_all(dest_dir: Path, models: list[str] | None = None,
              catalog: dict[str, str] | None = None) -> list[Path]:
    models = models or (available_models() if catalog is None else list(catalog))
    digest = source_hash()
    with tempfile.TemporaryDirectory(prefix="slfm_build_") as td:
        loader = compile_loader(Path(td) / "loader.so")
        return [build_fmu(m, Path(dest_dir), loader, digest, catalog) for m in models]
