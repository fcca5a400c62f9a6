"""The cache of unzipped FMUs (orchestrator/slave.py, Extracted): one entry per file
content, reused by later processes, never a directory another user can write to."""
from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
from conftest import fmu_file

from orchestrator.slave import Extracted


@pytest.fixture
def fresh(monkeypatch):
    """Extracted as a new process sees it (the class keeps per-process state)."""
    monkeypatch.setattr(Extracted, "_dirs", {})
    monkeypatch.setattr(Extracted, "_temporary", [])
    monkeypatch.setattr(Extracted, "_pruned", False)

    def new_process():
        Extracted._dirs.clear()
        Extracted._pruned = False

    return new_process


def test_an_fmu_is_unzipped_once_under_its_hash_with_bytecode(tmp_path, monkeypatch, fresh):
    root = tmp_path / "cache"
    monkeypatch.setenv("SLFM_FMU_CACHE", str(root))
    a = tmp_path / "a.fmu"
    shutil.copyfile(fmu_file("Trajectory"), a)
    d = Path(Extracted().get(a))
    assert d.parent == root and d.name == hashlib.sha256(a.read_bytes()).hexdigest()
    assert (d / "modelDescription.xml").is_file()
    assert list((d / "resources").rglob("*.pyc")), "the embedded package is compiled at unzip time"
    (d / "marker").write_text("kept")
    fresh()  # a later process: the entry is reused, not unzipped again
    assert Path(Extracted().get(a)) == d and (d / "marker").is_file()
    b = tmp_path / "b.fmu"  # the same content elsewhere: the same entry
    shutil.copyfile(a, b)
    assert Path(Extracted().get(b)) == d
    other = Path(Extracted().get(fmu_file("Impedance")))
    assert other != d and other.parent == root
    assert sorted(p.name for p in root.iterdir()) == sorted([d.name, other.name]), "no leftover unzip directory"
    Extracted.remove_all()
    assert d.is_dir(), "the cache outlives the process"


@pytest.mark.parametrize("setting", ["group-writable", "off"])
def test_without_a_private_cache_each_process_unzips_into_a_temporary_directory(tmp_path, monkeypatch, fresh,
                                                                               setting):
    root = tmp_path / "cache"
    root.mkdir()
    if setting == "group-writable":
        root.chmod(0o775)  # another user's code could be put there and run
        monkeypatch.setenv("SLFM_FMU_CACHE", str(root))
    else:
        monkeypatch.setenv("SLFM_FMU_CACHE", "")
    d = Path(Extracted().get(fmu_file("Trajectory")))
    assert root not in d.parents and (d / "modelDescription.xml").is_file()
    assert not list(root.iterdir())
    Extracted.remove_all()
    assert not d.exists()
