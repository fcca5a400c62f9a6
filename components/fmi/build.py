"""Turn each block into an FMI 2.0 co-simulation FMU: ``fmus/<ModelName>.fmu``.

Layout of a built FMU::

    modelDescription.xml                 from the facade's to_xml()
    binaries/linux64/<Model>.so          our native loader (components/native)
    binaries/linux64/libpythonfmu-export.so   pythonfmu's FMI library
    binaries/linux64/libslfm-pythonfmu-exit.so   defuses pythonfmu's exit-time bug
    resources/slavemodule.txt            -> slfm_<Model>_<hash>_slave
    resources/slfm_<Model>_<hash>_slave.py    imports the facade class
    resources/slfm_<Model>_<hash>/       this ``components`` package, renamed
    resources/pythonfmu/                 pythonfmu's Python side
    resources/slfm_python.txt            interpreter paths for non-Python hosts
    resources/requirements.txt           run-time packages, for ``pythonfmu deploy``

``build_all`` also builds the native plant, ``fmus/native/FlexibleLinkPlant.fmu``
(see build_native_plant).

The package is embedded under a name unique to the model and to the source
hash because every FMU in a process shares one interpreter and one
``sys.modules``: two FMUs (or two versions of one) must never collide.

We write the zip ourselves instead of calling ``pythonfmu.FmuBuilder``: the
builder offers no way to replace the binary, its GUID is random per build, and
its zip carries timestamps; ours is reproducible from the sources.
"""
from __future__ import annotations

import hashlib
import importlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import zipfile
from importlib import metadata
from pathlib import Path
from xml.dom.minidom import parseString
from xml.etree.ElementTree import tostring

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


def pythonfmu_dir() -> Path:
    """The installed pythonfmu package, found through its distribution rather
    than ``import pythonfmu``: in a process that has run one of our FMUs,
    ``pythonfmu`` may be the copy embedded in that FMU's resources (pythonfmu
    puts them first on sys.path), which has no binaries to build from."""
    d = Path(metadata.distribution("pythonfmu").locate_file("pythonfmu"))
    if not (d / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so").is_file():
        raise BuildError(f"pythonfmu's FMI library not found under {d}")
    return d


def available_models() -> list[str]:
    return [m for m, mod in CATALOG.items() if (COMPONENTS_DIR / (mod.replace(".", "/") + ".py")).is_file()]


def source_hash() -> str:
    h = hashlib.sha256()
    h.update(metadata.version("pythonfmu").encode())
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
           str(NATIVE_DIR / "interrupt_guard.c"),
           "-o", str(out), "-ldl", "-lpthread"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise BuildError(f"compiling the loader failed:\n{' '.join(cmd)}\n{r.stderr}")
    # beside the loader, shipped by build_fmu: see components/native/pythonfmu_exit.c
    fix = out.parent / PYTHONFMU_EXIT_LIB
    cmd = [cc, "-shared", "-fPIC", "-O2", "-Wall", "-Wextra", str(NATIVE_DIR / "pythonfmu_exit.c"), "-o", str(fix)]
    r = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise BuildError(f"compiling the pythonfmu exit fix failed:\n{' '.join(cmd)}\n{r.stderr}")
    return out


PYTHONFMU_EXIT_LIB = "libslfm-pythonfmu-exit.so"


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


# what the embedded components import at run time; pinned to the build's versions
_RUNTIME_PACKAGES = ("numpy", "scipy", "filterpy")


def _requirements() -> str:
    """resources/requirements.txt: lets ``pythonfmu deploy`` install the run-time packages
    into another machine's interpreter (docs/interop.md)."""
    from importlib.metadata import PackageNotFoundError, version

    lines = ["# run-time packages of this FMU, as built; see docs/interop.md"]
    for name in _RUNTIME_PACKAGES:
        try:
            lines.append(f"{name}=={version(name)}")
        except PackageNotFoundError:
            continue
    return "\n".join(lines) + "\n"


def _model_description(model: str, module: str, guid: str) -> bytes:
    mod = importlib.import_module(f"components.{module}")
    cls = getattr(mod, model)
    instance = cls(instance_name="build", resources=None)
    xml = instance.to_xml()
    xml.set("guid", "{" + guid + "}")
    return parseString(tostring(xml, "UTF-8")).toprettyxml(encoding="UTF-8")


def _slave_source(model: str, pkg: str, module: str, guid: str) -> str:
    # pythonfmu re-executes this file with the module's dict as globals on
    # every fmi2Instantiate and then drops one reference too many to that dict
    # (Py_DECREF of the borrowed PyModule_GetDict result in its findClass).
    # Each execution therefore takes one reference back, so a second instance
    # in the same process does not find the dict freed under it.  The class
    # learns its FMU's GUID here: serialised states carry it.
    return (f"# generated by slfm build: the facade of {model}\n"
            f"from {pkg}.fmi.base import hold_reference\n"
            f"from {pkg}.{module} import {model}\n"
            f"{model}.fmu_guid = {'{' + guid + '}'!r}\n"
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
    pyfmu_dir = pythonfmu_dir()
    with zipfile.ZipFile(tmp, "w") as zf:
        _add(zf, "modelDescription.xml", _model_description(model, module, guid))
        _add(zf, f"binaries/linux64/{model}.so", loader.read_bytes())
        _add(zf, "binaries/linux64/libpythonfmu-export.so",
             (pyfmu_dir / "resources" / "binaries" / "linux64" / "libpythonfmu-export.so").read_bytes())
        exit_fix = loader.parent / PYTHONFMU_EXIT_LIB
        if exit_fix.is_file():
            _add(zf, f"binaries/linux64/{PYTHONFMU_EXIT_LIB}", exit_fix.read_bytes())
        _add(zf, "resources/slavemodule.txt", slave.encode())
        _add(zf, f"resources/{slave}.py",
             _slave_source(model, pkg, module, guid).encode())
        _add(zf, "resources/slfm_python.txt", _python_paths().encode())
        _add(zf, "resources/requirements.txt", _requirements().encode())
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
        built = [build_fmu(m, Path(dest_dir), loader, digest, catalog) for m in models]
    if catalog is None and "FlexibleLinkPlant" in models:
        built.append(build_native_plant(Path(dest_dir) / "native"))
    return built


# -- the native plant ------------------------------------------------------------------
#
# fmus/native/FlexibleLinkPlant.fmu: the same plant in C (components/native/plant),
# a drop-in replacement for the Python one.  Its modelDescription is the Python
# facade's, with its own GUID and generation tool, and the C code reads names,
# value references, types and start values from a header generated from that
# XML: the two plants cannot drift apart at the interface without the build
# failing (the C code names the variables it uses).

NATIVE_PLANT_DIR = NATIVE_DIR / "plant"


def _native_plant_xml():
    from components.plant.fmu import FlexibleLinkPlant

    facade = FlexibleLinkPlant(instance_name="build", resources=None)
    return facade.to_xml(), {v.name: v for v in FlexibleLinkPlant.variables}


def _native_vars_header(xml, specs: dict, guid: str) -> str:
    rows = []
    for sv in xml.find("ModelVariables"):
        name = sv.get("name")
        typ = sv[0].tag
        if typ not in ("Real", "Integer", "Boolean"):
            raise BuildError(f"native plant: variable {name} has type {typ}, which the C code does not handle")
        if not name.isidentifier():
            raise BuildError(f"native plant: variable name {name!r} is not a C identifier")
        start = specs[name].start
        rows.append((int(sv.get("valueReference")), name, typ[0], sv.get("causality")[0], start))
    rows.sort()
    if [r[0] for r in rows] != list(range(len(rows))):
        raise BuildError("native plant: value references are not 0..N-1")
    out = ["/* generated by components/fmi/build.py from FlexibleLinkPlant.to_xml(): do not edit */",
           f"#define NV {len(rows)}", f'#define MODEL_GUID "{{{guid}}}"']
    out += [f"#define VR_{name} {vr}" for vr, name, *_ in rows]
    out.append("static const char VAR_TYPE[NV + 1] = \"" + "".join(r[2] for r in rows) + "\";")
    out.append("static const char VAR_CAUS[NV + 1] = \"" + "".join(r[3] for r in rows) + "\";")
    out.append("static const double VAR_START[NV] = {" + ", ".join(repr(float(r[4])) for r in rows) + "};")
    out.append("static const char *const VAR_NAME[NV] = {" + ", ".join(f'"{r[1]}"' for r in rows) + "};")
    return "\n".join(out) + "\n"


def native_plant_defines() -> list[str]:
    """Compiler flags carrying the Python plant's integrator constants into the C plant."""
    from components import beam
    from components.plant import model

    slopes = [float(c) for c in model.FRICTION_SLOPES]
    if slopes != sorted(slopes, reverse=True) or len(set(slopes)) != len(slopes):
        raise BuildError("FRICTION_SLOPES must be strictly decreasing (both plants bisect its midpoints)")
    refine = int(model.MAX_REFINE)
    return [f"-DPM_N_SLOPES={len(slopes)}", f"-DPM_MAX_REFINE={refine}", f"-DPM_GAUSS_N={len(beam._GAUSS_X)}",
            "-DPM_FRICTION_SLOPES={" + ",".join(repr(c) for c in slopes) + "}"]


def build_native_plant(dest_dir: Path) -> Path:
    """Compile components/native/plant into ``dest_dir/FlexibleLinkPlant.fmu``."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise BuildError("no C compiler (cc/gcc) on PATH: the native plant is compiled at build time")
    xml, specs = _native_plant_xml()
    xml.set("generationTool", "slfm native build (components/native/plant)")
    xml.set("description", xml.get("description", "") + " (native C implementation)")
    xml.set("guid", "")  # pythonfmu's is random per instance; ours is a hash of what defines the FMU
    sources = sorted(NATIVE_PLANT_DIR.glob("*.[ch]"))
    h = hashlib.sha256()
    for f in sources:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    h.update(tostring(xml, "UTF-8"))
    h.update(" ".join(native_plant_defines()).encode())
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"slfm:native:FlexibleLinkPlant:{h.hexdigest()}"))
    xml.set("guid", "{" + guid + "}")
    header = _native_vars_header(xml, specs, guid)
    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / "FlexibleLinkPlant.fmu"
    with tempfile.TemporaryDirectory(prefix="slfm_native_") as td:
        gen = Path(td)
        (gen / "plant_vars.h").write_text(header)
        so = gen / "FlexibleLinkPlant.so"
        # -ffp-contract=off: no fused multiply-adds, so that the C plant rounds as numpy does
        cmd = [cc, "-shared", "-fPIC", "-O2", "-std=gnu11", "-fvisibility=hidden", "-ffp-contract=off",
               "-Wall", "-Wextra", "-Wno-unused-parameter", *native_plant_defines(),
               f"-I{_fmi_headers()}", f"-I{gen}",
               *[str(f) for f in sources if f.suffix == ".c"], "-o", str(so), "-lm", "-pthread"]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise BuildError(f"compiling the native plant failed:\n{' '.join(cmd)}\n{r.stderr}")
        tmp = target.with_name(f".FlexibleLinkPlant.{os.getpid()}.tmp")
        with zipfile.ZipFile(tmp, "w") as zf:
            _add(zf, "modelDescription.xml", parseString(tostring(xml, "UTF-8")).toprettyxml(encoding="UTF-8"))
            _add(zf, "binaries/linux64/FlexibleLinkPlant.so", so.read_bytes())
            for f in sources:
                _add(zf, f"sources/{f.name}", f.read_bytes())
            _add(zf, "sources/plant_vars.h", header.encode())
            # the command that built the binary, for rebuilding from sources/ elsewhere
            rebuild = ["cc", "-shared", "-fPIC", "-O2", "-std=gnu11", "-fvisibility=hidden",
                       "-ffp-contract=off", *(f"'{d}'" for d in native_plant_defines()),
                       '-I"${FMI_HEADERS:?directory of fmi2Functions.h}"', "-I.", "model.c", "fmu.c",
                       "-o", "FlexibleLinkPlant.so", "-lm", "-pthread"]
            _add(zf, "sources/build.sh", ("#!/bin/sh\n# generated by components/fmi/build.py\n"
                                          "cd \"$(dirname \"$0\")\" && " + " ".join(rebuild) + "\n").encode())
        tmp.replace(target)
    return target
