"""The repository stands on its own: every design reference points at docs/design.md, and every
section it cites is there."""
from __future__ import annotations

import re
import subprocess

from conftest import ROOT

TEXT = (".py", ".md", ".toml", ".c", ".h", ".txt", ".cfg", "")


def _tracked_text_files():
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for name in names:
        path = ROOT / name
        if path.suffix in TEXT and path.is_file():
            try:
                yield name, path.read_text(encoding="utf-8")
            except UnicodeDecodeError:
                continue


def test_no_reference_to_the_design_notes_outside_the_repository():
    stray = [name for name, text in _tracked_text_files()
             if name != "tests/test_repository.py" and ("DESIGN.md" in text or "../shared" in text)]
    assert not stray, f"references outside the repository in {stray}"


def test_every_cited_section_of_docs_design_exists():
    sections = set(re.findall(r"^## (\d+)\. ", (ROOT / "docs" / "design.md").read_text(encoding="utf-8"), re.M))
    assert len(sections) >= 13
    missing = []
    for name, text in _tracked_text_files():
        for m in re.finditer(r"docs/design\.md sections? ([\d, and-]+)", text):
            for n in re.findall(r"\d+", m.group(1)):
                if n not in sections:
                    missing.append(f"{name}: section {n}")
    assert not missing, missing
