"""How the blocks' code hangs together (docs/components.md): one defaults declaration per
block, read by model and facade; the shared Lawson integrator; a builder that imports
no block and FMUs that ship only the modules their facade imports."""
from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from conftest import fmu_file

from components import lawson
from components.fmi import build

ROOT = Path(__file__).resolve().parents[1]
pytest_plugins = ("orch_support",)  # the test_fmus fixture


def _blocks():
    from components.impedance import fmu as imp_fmu
    from components.impedance import model as imp
    from components.observer import fmu as obs_fmu
    from components.observer import model as obs
    from components.plant import fmu as plant_fmu
    from components.plant import model as plant
    from components.trajectory import fmu as traj_fmu
    from components.trajectory import model as traj

    return [(plant.PlantModel, plant.DEFAULTS, plant_fmu.FlexibleLinkPlant),
            (obs.ObserverModel, obs.DEFAULTS, obs_fmu.ForceObserver),
            (traj.TrajectoryModel, traj.DEFAULTS, traj_fmu.Trajectory),
            (imp.ImpedanceModel, imp.DEFAULTS, imp_fmu.Impedance)]


@pytest.mark.parametrize("model, defaults, facade", _blocks(), ids=lambda x: getattr(x, "__name__", ""))
def test_model_and_facade_take_their_defaults_from_the_declaration(model, defaults, facade):
    sig = inspect.signature(model.__init__).parameters
    starts = {v.name: v.start for v in facade.variables}
    for f in dataclasses.fields(defaults):
        value = getattr(defaults, f.name)
        assert sig[f.name].default == value, f"{model.__name__}({f.name}=...)"
        if f.name in starts:  # the observer's theta_0/alpha_0 are its first readings in the FMU
            assert starts[f.name] == value and type(starts[f.name]) in (type(value), int), f"{facade.__name__}.{f.name}"


def test_the_sensors_defaults_are_the_facades_starts():
    from components.plant.fmu import FlexibleLinkPlant
    from components.plant.model import SENSORS

    starts = {v.name: v.start for v in FlexibleLinkPlant.variables}
    for f in dataclasses.fields(SENSORS):
        assert starts[f.name] == getattr(SENSORS, f.name)


def test_the_lawson_helpers():
    # -sech^2 = -1 (theta' = 0): the whole slope in the linear part; 0 (saturated): none
    assert lawson.FRICTION_SLOPES[lawson.nearest_slope(-1.0)] == 1.0
    assert lawson.nearest_slope(0.0) == lawson.NO_SLOPE and lawson.FRICTION_SLOPES[lawson.NO_SLOPE] == 0.0
    assert lawson.FRICTION_SLOPES[lawson.nearest_slope(-0.62)] == 0.6
    assert lawson.substeps(1e-3, 1e-3) == 1 and lawson.substeps(1e-3 * (1 + 1e-12), 1e-3) == 1
    assert lawson.substeps(2.5e-3, 1e-3) == 3
    import numpy as np

    A, b = np.array([[0.0, 1.0], [-4.0, -0.4]]), np.array([0.0, 2.0])
    E, G = lawson.blocks(lawson.held_input_exponential(A, b, 0.1))
    from scipy.linalg import expm

    np.testing.assert_allclose(E, expm(A * 0.1), rtol=1e-13)
    np.testing.assert_allclose(G, np.linalg.solve(A, (E - np.eye(2)) @ b), rtol=1e-12)


def test_the_plant_and_the_observer_integrate_with_the_shared_module():
    from components.observer import model as obs
    from components.plant import model as plant

    for m in (plant, obs):
        assert m.FRICTION_SLOPES is lawson.FRICTION_SLOPES and m.nearest_slope is lawson.nearest_slope
        assert "expm_taylor" not in vars(m)  # the exponentials come from lawson.held_input_exponential


def test_the_builder_imports_no_block():
    code = ("import json, sys, components.fmi.build; "
            "print(json.dumps(sorted(m for m in sys.modules if m.startswith('components'))))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    loaded = json.loads(out)
    assert loaded and all(m == "components" or m.startswith("components.fmi") for m in loaded), loaded
    # nor later, inside a function: every import statement it has names the FMI layer or no module of ours
    for node in ast.walk(ast.parse((ROOT / "components" / "fmi" / "build.py").read_text())):
        if isinstance(node, ast.ImportFrom):
            name = node.module or ""
            assert node.level == 1 or not name.startswith("components") or name.startswith("components.fmi"), name
            assert node.level <= 1, ast.unparse(node)
        elif isinstance(node, ast.Import):
            assert not [a.name for a in node.names if a.name.startswith("components")], ast.unparse(node)


def _tree(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)


def test_shipped_sources_follow_the_imports(tmp_path, monkeypatch):
    _tree(tmp_path, {"__init__.py": "", "blk/__init__.py": "", "unused.py": "x = 1\n",
                     "blk/fmu.py": "import math\nfrom ..shared import f\nfrom . import helper\n",
                     "blk/helper.py": "def g():\n    from components.deep.leaf import h\n",
                     "shared.py": "import numpy\n", "deep/__init__.py": "", "deep/leaf.py": "", "other/x.py": ""})
    monkeypatch.setattr(build, "COMPONENTS_DIR", tmp_path)
    got = sorted(p.relative_to(tmp_path).as_posix() for p in build.shipped_sources("blk.fmu"))
    assert got == ["__init__.py", "blk/__init__.py", "blk/fmu.py", "blk/helper.py", "deep/__init__.py",
                   "deep/leaf.py", "shared.py"]
    _tree(tmp_path, {"bad/__init__.py": "", "bad/fmu.py": "from ..missing import y\n"})
    with pytest.raises(build.BuildError, match="components.missing"):
        build.shipped_sources("bad.fmu")
    _tree(tmp_path, {"bad/fmu.py": "from ...outside import y\n"})
    with pytest.raises(build.BuildError, match="leaves the components package"):
        build.shipped_sources("bad.fmu")


def test_a_shipped_fmu_holds_its_own_modules_only():
    with zipfile.ZipFile(fmu_file("FlexibleLinkPlant")) as zf:
        names = [n.split("/", 2)[2] for n in zf.namelist() if n.startswith("resources/slfm_FlexibleLinkPlant_")
                 and n.count("/") >= 2]
    assert "plant/model.py" in names and "lawson.py" in names and "fmi/base.py" in names
    assert not [n for n in names if n.startswith(("testing/", "observer/", "ttarc/", "native/"))
                or n in ("fmi/build.py", "fmi/win64.py")]


def test_the_test_blocks_ship_in_the_test_fmus(test_fmus):
    with zipfile.ZipFile(test_fmus["Gain"]) as zf:
        names = zf.namelist()
    assert any(n.endswith("/testing/blocks.py") for n in names)
    assert not any(n.endswith(("/plant/model.py", "/fmi/build.py")) for n in names)
