"""Every native FMU is a standard source FMU (FMI 2.0 <SourceFiles>, and an FMI
3.0 sources/buildDescription.xml): a tool compiles sources/ from the FMU alone,
with no definitions, and the binary it builds steps exactly as the shipped one."""
from __future__ import annotations

import ctypes
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.model_description import read_build_description
from fmpy.validation import validate_fmu
from native_support import drive, native_fmu, native_models, smooth_inputs

MODELS = native_models()


def _unzip(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(dest)
    return dest


def _zip(src: Path, fmu: Path) -> Path:
    with zipfile.ZipFile(fmu, "w") as zf:
        for f in sorted(src.rglob("*")):
            if f.is_file():
                zf.write(f, f.relative_to(src).as_posix())
    return fmu


@pytest.mark.parametrize("model", MODELS)
def test_declares_its_sources(model):
    fmu = native_fmu(model)
    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as zf:
        shipped = sorted(Path(n).name for n in zf.namelist() if n.startswith("sources/") and n.endswith(".c"))
    (bc,) = md.buildConfigurations  # from <SourceFiles> in CoSimulation
    assert bc.modelIdentifier == model and sorted(bc.sourceFileSets[0].sourceFiles) == shipped
    (fmi3,) = read_build_description(str(fmu), validate=True)  # against FMI 3.0's schema
    assert fmi3.modelIdentifier == model
    (fs,) = fmi3.sourceFileSets
    assert sorted(fs.sourceFiles) == shipped and fs.language == "C99" and not fs.preprocessorDefinitions
    assert validate_fmu(str(fmu)) == []


@pytest.mark.parametrize("model", MODELS)
def test_sources_compile_alone_with_no_definitions(model, tmp_path):
    """The plainest compile there is: no -D, no -I, no -std; -fPIC only because
    a shared library needs it on x86-64."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        pytest.skip("no C compiler")
    d = _unzip(native_fmu(model), tmp_path / "fmu")
    so = tmp_path / "plain.so"
    r = subprocess.run(f"{cc} -shared -fPIC sources/*.c -o {so} -lm", shell=True, cwd=d,
                       capture_output=True, text=True, check=False)
    assert r.returncode == 0, r.stderr
    lib = ctypes.CDLL(str(so))
    assert lib.fmi2DoStep and lib.fmi2SerializeFMUstate


@pytest.fixture(scope="module")
def rebuilt(tmp_path_factory):
    """model -> the FMU with binaries/ stripped and rebuilt by fmpy's source-FMU build."""
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.fail("cmake is missing (make fmus installs it): fmpy's source-FMU build needs it")
    out = {}
    for model in MODELS:
        d = _unzip(native_fmu(model), tmp_path_factory.mktemp(model) / "fmu")
        shutil.rmtree(d / "binaries")
        build_platform_binary(d, tmp_path_factory.mktemp(f"{model}_build"))
        assert (d / "binaries" / "linux64" / f"{model}.so").is_file()
        out[model] = _zip(d, d.parent / f"{model}.fmu")
    return out


@pytest.mark.parametrize("model", MODELS)
def test_rebuilt_by_fmpy_steps_as_the_shipped_binary(model, rebuilt):
    fmu = native_fmu(model)
    inputs = smooth_inputs(fmu, 2001)  # 2 s: past the first transition of Trajectory
    shipped = drive(fmu, None, inputs, steps=2000)
    again = drive(rebuilt[model], None, inputs, steps=2000)
    diff = max(float(np.max(np.abs(shipped[k] - again[k]))) for k in shipped)
    print(f"{model}: {len(shipped)} outputs over 2000 steps, max |shipped - rebuilt| = {diff:.3g}")
    assert all(np.array_equal(shipped[k], again[k]) for k in shipped)
    assert any(np.ptp(v) > 0 for v in shipped.values())  # the inputs did move the block
