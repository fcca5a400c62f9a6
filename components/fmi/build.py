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

``build_all`` also builds every native block, ``fmus/native/<Model>.fmu``
(see build_native).

The package is embedded under a name unique to the model and to the source
hash because every FMU in a process shares one interpreter and one
``sys.modules``: two FMUs (or two versions of one) must never collide.

We write the zip ourselves instead of calling ``pythonfmu.FmuBuilder``: the
builder offers no way to replace the binary, its GUID is random per build, and
its zip carries timestamps; ours is reproducible from the sources.
"""
from __future__ import annotations

import ast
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
from xml.etree.ElementTree import Element, SubElement, tostring

from .me import add_to as me_add_to
from .me import declared as me_declared
from .packing import BuildError, zip_entry
from .win64 import add_win64_binary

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
           str(NATIVE_DIR / "interrupt_guard.c"), str(NATIVE_DIR / "py_calls.c"),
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


def _module_file(name: str) -> Path | None:
    """The file of module ``name`` (dotted, inside ``components``; "" is the package itself)."""
    base = COMPONENTS_DIR.joinpath(*name.split(".")) if name else COMPONENTS_DIR
    for f in (base.with_suffix(".py") if name else None, base / "__init__.py"):
        if f is not None and f.is_file():
            return f
    return None


def _imported_modules(name: str, path: Path) -> set[str]:
    """Modules of ``components`` that the source of module ``name`` imports (anywhere in it,
    relative or as ``components.*``); what it imports from elsewhere is not the build's to ship."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".") if package else []
                if node.level - 1 > len(parts):
                    raise BuildError(f"{path}: a relative import leaves the components package")
                base = ".".join(parts[:len(parts) - (node.level - 1)] + ([node.module] if node.module else []))
            elif node.module == "components" or (node.module or "").startswith("components."):
                base = node.module.removeprefix("components").lstrip(".")
            else:
                continue
            found.add(base)
            # ``from . import state_format``: the names may be modules themselves
            found.update(f"{base}.{a.name}" if base else a.name for a in node.names
                         if _module_file(f"{base}.{a.name}" if base else a.name) is not None)
        elif isinstance(node, ast.Import):
            found.update(a.name.removeprefix("components").lstrip(".") for a in node.names
                         if a.name == "components" or a.name.startswith("components."))
    return found


def shipped_sources(module: str) -> list[Path]:
    """The Python files an FMU whose facade is ``components.<module>`` ships: that module,
    every module of ``components`` it imports, directly or through others, and the
    ``__init__.py`` of each package on their way.  Nothing else: not the other blocks,
    not the build, not the test blocks."""
    todo, seen, files = [module], set(), set()
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        path = _module_file(name)
        if path is None:
            raise BuildError(f"components.{module} imports components.{name}, which has no source file")
        files.add(path)
        parts = name.split(".") if name else []
        todo += [".".join(parts[:k]) for k in range(len(parts))]  # the packages it lies in
        todo += sorted(_imported_modules(name, path))
    return sorted(files)


def _add(zf: zipfile.ZipFile, arcname: str, data: bytes) -> None:
    zf.writestr(zip_entry(arcname), data)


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
        for f in shipped_sources(module):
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
    if catalog is None:
        for version, sub in NATIVE_DIRS.items():
            built += [build_native(block, Path(dest_dir) / sub, version) for block in native_blocks()
                      if native_model_name(block) in models]
    return built


# -- native FMUs -----------------------------------------------------------------------
#
# fmus/native/<Model>.fmu: a block in C, a drop-in replacement for its Python FMU.
# Each directory components/native/<block>/ with a model.c and an fmu.c is one
# native block; <block> is the Python block's package (components/<block>/fmu.py).
# Its FMU is compiled from the shared FMI layer (components/native/fmi2), the
# shared numerics (components/native/common) and the block's own sources.  Its
# modelDescription is the Python facade's, with its own GUID and generation
# tool; the C code reads names, value references, types and start values from
# vars.h, generated from that XML, so the two FMUs cannot drift apart at the
# interface without the build failing (a facade names the variables it uses).
# Constants the C code takes from the Python model go into a generated
# config.h (components/native/<block>/config.py: defines()).  See docs/native.md.

NATIVE_LAYER_DIR = NATIVE_DIR / "fmi2"
# the FMI 3.0 entry points, an adapter over the FMI 2.0 layer (docs/native.md)
NATIVE_LAYER3_DIR = NATIVE_DIR / "fmi3"
# where build_all puts each FMI version's native FMUs, under the FMU directory
NATIVE_DIRS = {"2.0": "native", "3.0": "native3"}
NATIVE_COMMON_DIR = NATIVE_DIR / "common"
# -ffp-contract=off: no fused multiply-adds, so that the C blocks round as numpy does
NATIVE_CFLAGS = ["-O2", "-std=c99", "-fvisibility=hidden", "-ffp-contract=off"]
_CAUSALITY = {"parameter": "p", "calculatedParameter": "c", "input": "i", "output": "o", "local": "l",
              "independent": "x"}
_VARIABILITY = {"constant": "n", "fixed": "f", "tunable": "t", "discrete": "d", "continuous": "c"}


def native_blocks() -> list[str]:
    """Block directories under components/native/ that have a model.c and an fmu.c."""
    return sorted(d.name for d in NATIVE_DIR.iterdir()
                  if d.is_dir() and (d / "model.c").is_file() and (d / "fmu.c").is_file())


def native_model_name(block: str) -> str:
    """The model whose Python facade lives in components/<block>/."""
    for model, module in CATALOG.items():
        if module.split(".")[0] == block:
            return model
    raise BuildError(f"native block {block!r}: no Python facade components/{block}/fmu.py in the catalog")


def native_source_files(block: str, fmi_version: str = "2.0") -> list[Path]:
    """The hand-written C sources of one native FMU: layer (for FMI 3.0 also its
    adapter), common numerics, the block's own."""
    block_dir = NATIVE_DIR / block
    if not ((block_dir / "model.c").is_file() and (block_dir / "fmu.c").is_file()):
        raise BuildError(f"native block {block!r}: {block_dir} needs a model.c and an fmu.c")
    layers = (NATIVE_LAYER_DIR,) + ((NATIVE_LAYER3_DIR,) if fmi_version == "3.0" else ())
    files = [f for d in (*layers, NATIVE_COMMON_DIR, block_dir) for f in sorted(d.glob("*.[ch]"))]
    seen: dict[str, Path] = {}
    for f in files:  # sources/ is flat: one name, one file
        if f.name in seen:
            raise BuildError(f"native block {block!r}: {f} and {seen[f.name]} have the same name")
        seen[f.name] = f
    for generated in ("vars.h", "config.h"):
        if generated in seen:
            raise BuildError(f"native block {block!r}: {seen[generated]} has the name of a generated header")
    return files


def native_config_header(block: str) -> str:
    """config.h: constants the C code takes from the Python models (what -D flags would carry),
    from ``defines()`` of components/native/common/config.py and of the block's own config.py."""
    defines: dict[str, str] = {}
    for part in ("common", block):
        if not (NATIVE_DIR / part / "config.py").is_file():
            continue
        mod = importlib.import_module(f"components.native.{part}.config")
        try:
            extra = mod.defines()
        except ValueError as exc:
            raise BuildError(f"native block {block!r}: components/native/{part}/config.py: {exc}") from None
        clash = set(extra) & set(defines)
        if clash:
            raise BuildError(f"native block {block!r}: components/native/{part}/config.py redefines "
                             f"{', '.join(sorted(clash))}")
        defines.update(extra)
    me = me_declared(block, NATIVE_DIR)
    if me is not None:
        defines.update(me.defines())
    guard = "SLFM_CONFIG_H"
    lines = [f"/* generated by components/fmi/build.py for components/native/{block}: do not edit */",
             f"#ifndef {guard}", f"#define {guard}"]
    lines += [f"#define {k} {v}" for k, v in defines.items()]
    lines.append(f"#endif /* {guard} */")
    return "\n".join(lines) + "\n"


def _native_xml(block: str):
    model = native_model_name(block)
    mod = importlib.import_module(f"components.{CATALOG[model]}")
    cls = getattr(mod, model)
    facade = cls(instance_name="build", resources=None)
    xml = facade.to_xml()
    xml.set("generationTool", f"slfm native build (components/native/{block})")
    xml.set("description", xml.get("description", "") + " (native C implementation)")
    xml.set("guid", "")  # pythonfmu's is random per instance; ours is a hash of what defines the FMU
    return model, xml, {v.name: v for v in cls.variables}


def native_vars_header(model: str, xml, specs: dict, guid: str) -> str:
    """vars.h: the variables of the modelDescription, for the layer and the block's facade."""
    rows = []
    for sv in xml.find("ModelVariables"):
        name = sv.get("name")
        typ = sv[0].tag
        if typ not in ("Real", "Integer", "Boolean"):
            raise BuildError(f"native {model}: variable {name} has type {typ}, which the C layer does not handle")
        if not name.isidentifier():
            raise BuildError(f"native {model}: variable name {name!r} is not a C identifier")
        caus, vari = sv.get("causality", "local"), sv.get("variability", "continuous")
        rows.append((int(sv.get("valueReference")), name, typ[0], _CAUSALITY[caus], _VARIABILITY[vari],
                     float(specs[name].start) if name in specs else 0.0))  # Model Exchange's locals: 0
    rows.sort()
    if [r[0] for r in rows] != list(range(len(rows))):
        raise BuildError(f"native {model}: value references are not 0..N-1")
    out = [f"/* generated by components/fmi/build.py from {model}.to_xml(): do not edit */",
           "#ifndef SLFM_VARS_H", "#define SLFM_VARS_H",
           f'#define MODEL_IDENTIFIER "{model}"', f'#define MODEL_GUID "{{{guid}}}"', f"#define NV {len(rows)}"]
    out += [f"#define VR_{name} {vr}" for vr, name, *_ in rows]
    out.append("#ifdef VARS_TABLES /* read by the FMI layer; a facade needs only VR_* */")
    out.append("static const char VAR_TYPE[NV + 1] = \"" + "".join(r[2] for r in rows) + "\";")
    out.append("static const char VAR_CAUS[NV + 1] = \"" + "".join(r[3] for r in rows) + "\";")
    out.append("static const char VAR_VARI[NV + 1] = \"" + "".join(r[4] for r in rows) + "\";")
    out.append("static const double VAR_START[NV] = {" + ", ".join(repr(r[5]) for r in rows) + "};")
    out.append("static const char *const VAR_NAME[NV] = {" + ", ".join(f'"{r[1]}"' for r in rows) + "};")
    out += ["#endif", "#endif"]
    return "\n".join(out) + "\n"


def _cc() -> str:
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        raise BuildError("no C compiler (cc/gcc) on PATH: the native FMUs are compiled at build time")
    return cc


# the FMI 2.0 headers shipped in sources/, so that sources/*.c compiles from the FMU alone
_FMI2_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
_FMI3_HEADERS = ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")
# the C standard the sources keep to (checked by tests/test_native_sources.py)
NATIVE_LANGUAGE = "C99"


def _declare_sources(xml, c_files: list[str]) -> None:
    """<SourceFiles> in the CoSimulation (and ModelExchange) element: FMI 2.0's source-FMU declaration."""
    for kind in ("ModelExchange", "CoSimulation"):
        el = xml.find(kind)
        if el is None:
            continue
        for old in el.findall("SourceFiles"):
            el.remove(old)
        files = SubElement(el, "SourceFiles")
        for name in c_files:
            SubElement(files, "File", name=name)


def native_build_description(model: str, c_files: list[str]) -> bytes:
    """sources/buildDescription.xml, in FMI 3.0's layout: the same build for FMI 3.0 tools."""
    root = Element("fmiBuildDescription", fmiVersion="3.0")
    bc = SubElement(root, "BuildConfiguration", modelIdentifier=model,
                    description="compile every source file into one shared library; no definitions needed")
    fs = SubElement(bc, "SourceFileSet", language=NATIVE_LANGUAGE)
    for name in c_files:
        SubElement(fs, "SourceFile", name=name)
    SubElement(bc, "Library", name="m", external="true", description="the C math library (libm)")
    return parseString(tostring(root, "UTF-8")).toprettyxml(encoding="UTF-8")


def build_native(block: str, dest_dir: Path, fmi_version: str = "2.0") -> Path:
    """Compile components/native/<block> into ``dest_dir/<Model>.fmu``, a standard
    source FMU too: ``sources/`` holds every file the binary was built from, and
    ``cc -shared -fPIC sources/*.c -lm`` rebuilds it with no flags.
    ``fmi_version`` "3.0": the FMI 3.0 FMU of the same model (md3.py)."""
    if fmi_version not in NATIVE_DIRS:
        raise BuildError(f"native block {block!r}: FMI version {fmi_version!r}; known: {', '.join(NATIVE_DIRS)}")
    cc = _cc()
    model, xml, specs = _native_xml(block)
    me = me_declared(block, NATIVE_DIR)
    try:
        indicators = me_add_to(xml, me) if me is not None else []
    except ValueError as exc:
        raise BuildError(f"native block {block!r}: {exc}") from None
    sources = native_source_files(block, fmi_version)
    config = native_config_header(block)
    c_files = sorted(f.name for f in sources if f.suffix == ".c")
    _declare_sources(xml, c_files)
    h = hashlib.sha256()
    for f in sources:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    h.update(tostring(xml, "UTF-8"))
    h.update(config.encode())
    tag = "native" if fmi_version == "2.0" else "native3"  # an FMI 3.0 twin has its own token
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"slfm:{tag}:{model}:{h.hexdigest()}"))
    xml.set("guid", "{" + guid + "}")
    header = native_vars_header(model, xml, specs, guid)
    if fmi_version == "3.0":
        from .md3 import to_fmi3

        me3 = None if me is None else {"needsExecutionTool": "false", "canBeInstantiatedOnlyOncePerProcess": "false",
                                       "canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
                                       "needsCompletedIntegratorStep": "false"}
        xml = to_fmi3(xml, "{" + guid + "}", model_exchange=me3, event_indicators=tuple(indicators))
    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / f"{model}.fmu"
    with tempfile.TemporaryDirectory(prefix="slfm_native_") as td:
        src = Path(td) / "sources"
        src.mkdir()
        for f in sources:
            shutil.copyfile(f, src / f.name)
        for name in _FMI2_HEADERS + (_FMI3_HEADERS if fmi_version == "3.0" else ()):
            shutil.copyfile(_fmi_headers() / name, src / name)
        (src / "vars.h").write_text(header)
        (src / "config.h").write_text(config)
        (src / "buildDescription.xml").write_bytes(native_build_description(model, c_files))
        so = Path(td) / f"{model}.so"
        cmd = [cc, "-shared", "-fPIC", *NATIVE_CFLAGS, "-Wall", "-Wextra", "-Wno-unused-parameter",
               f"-I{src}", *[str(src / f) for f in c_files], "-o", str(so), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if r.returncode != 0:
            raise BuildError(f"compiling the native {model} failed:\n{' '.join(cmd)}\n{r.stderr}")
        tmp = target.with_name(f".{model}.{os.getpid()}.tmp")
        with zipfile.ZipFile(tmp, "w") as zf:
            _add(zf, "modelDescription.xml", parseString(tostring(xml, "UTF-8")).toprettyxml(encoding="UTF-8"))
            platform = "linux64" if fmi_version == "2.0" else "x86_64-linux"  # FMI 3.0 names it by tuple
            _add(zf, f"binaries/{platform}/{model}.so", so.read_bytes())
            for f in sorted(src.iterdir()):
                _add(zf, f"sources/{f.name}", f.read_bytes())
        tmp.replace(target)
    return add_win64_binary(target)  # from sources/ alone, as a Windows tool would


def build_all_native(dest_dir: Path, fmi_version: str = "2.0") -> list[Path]:
    return [build_native(block, Path(dest_dir), fmi_version) for block in native_blocks()]
