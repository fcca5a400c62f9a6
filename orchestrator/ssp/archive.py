"""An SSP archive is untrusted input: unpacked only inside its own temporary
directory, its XML parsed without entities or network, its annotation JSON
checked against the shape our exports write (docs/reliability.md, "SSP").

Nothing in an archive can make the master read or print a file outside it:
entries with absolute paths, ``..``, backslashes, drive letters or symlink
modes are refused before anything is unpacked, and so are archives beyond
the size and entry bounds (limits.py).  The unpacked directories are removed
at exit, by the CLI before its fast exit, and at once when reading fails.
"""
from __future__ import annotations

import atexit
import json
import math
import shutil
import stat
import tempfile
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from lxml import etree

from ..files import file_version
from ..limits import hint, limit
from ..scenario import ScenarioError

_UNPACKED: dict[tuple[str, int, int], Path] = {}
# what reading a damaged zip raises besides BadZipFile (a bad deflate stream, an
# unknown compression method, an encrypted entry, a truncated member)
_ZIP_ERRORS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, NotImplementedError, RuntimeError,
               EOFError, ValueError, OSError)


def _entry_problem(info: zipfile.ZipInfo) -> str | None:
    name = info.filename
    if not name or "\\" in name or "\x00" in name:
        return "a backslash, NUL or empty name"
    p = PurePosixPath(name)
    if p.is_absolute() or (len(name) > 1 and name[1] == ":"):
        return "an absolute path"
    if ".." in p.parts:
        return "a '..' component"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "a symbolic link"
    return None


def unpack(path: Path) -> Path:
    """The archive's files in a temporary directory, once per process and archive version."""
    key = file_version(path)
    if key in _UNPACKED:
        return _UNPACKED[key]
    d = Path(tempfile.mkdtemp(prefix="slfm_ssp_"))
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
            if len(infos) > limit("ssp_entries"):
                raise ScenarioError(path, "zip entries", len(infos), f"too many files; {hint('ssp_entries')}")
            total = 0
            for info in infos:
                problem = _entry_problem(info)
                if problem:
                    # the name is not shown: it may be crafted to look like something else
                    raise ScenarioError(path, "zip entry", f"#{infos.index(info)}",
                                        f"refused: {problem} (entries must stay inside the archive)")
                total += info.file_size
            if total > limit("ssp_mb") * 2**20:
                raise ScenarioError(path, "zip entries", f"{total} bytes unpacked",
                                    f"too large; {hint('ssp_mb')}")
            for info in infos:
                target = (d / info.filename).resolve()
                if not target.is_relative_to(d.resolve()):
                    raise ScenarioError(path, "zip entry", f"#{infos.index(info)}", "refused: leaves the archive")
                zf.extract(info, d)
    except ScenarioError:
        shutil.rmtree(d, ignore_errors=True)
        raise
    except _ZIP_ERRORS as exc:
        shutil.rmtree(d, ignore_errors=True)
        raise ScenarioError(path, None, str(path), f"not an SSP archive: {exc}") from None
    _UNPACKED[key] = d
    return d


def forget(d: Path) -> None:
    """Remove one unpacked archive (reading it failed)."""
    for k, v in list(_UNPACKED.items()):
        if v == d:
            del _UNPACKED[k]
    shutil.rmtree(d, ignore_errors=True)


@atexit.register
def remove_unpacked() -> None:
    for d in _UNPACKED.values():
        shutil.rmtree(d, ignore_errors=True)
    _UNPACKED.clear()


def parse_xml(data: bytes, path, where: str) -> etree._Element:
    """XML without DTDs, entities or network access (no XXE, no entity expansion)."""
    parser = etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False, huge_tree=False)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise ScenarioError(path, where, "", f"malformed XML: {exc}") from None
    if root is None:
        raise ScenarioError(path, where, "", "malformed XML: no root element")
    return root


# -- the annotation our exports write (ssp._annotation) --------------------------------
def _is_num(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _is_scalar(x) -> bool:
    return isinstance(x, str) or isinstance(x, bool) or _is_num(x)


def _is_value(x) -> bool:
    return _is_scalar(x) or (isinstance(x, list) and all(_is_scalar(v) for v in x))


SOURCE_TYPES_IN_ARCHIVE = ("constant", "step", "table")


def check_annotation(text: str | None, path, where: str) -> dict:
    """The annotation's JSON, shaped as our exports write it; else a ScenarioError
    naming the key (``<where>.sources."plant.u".type``)."""
    if text is None:
        return {}
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise ScenarioError(path, where, "", f"malformed JSON: {exc}") from None
    except RecursionError:
        raise ScenarioError(path, where, "", "malformed JSON: nested too deeply") from None

    def bad(key, value, problem):
        return ScenarioError(path, f"{where}.{key}" if key else where, value, problem)

    if not isinstance(doc, dict):
        raise bad(None, type(doc).__name__, "must be a JSON object")
    shape = {"format": int, "step": "num", "start": "num", "stop": "num", "ordering": str,
             "order": "names", "seed": int, "sources": dict, "maps": dict, "record": dict, "scenario": str}
    for k, v in doc.items():
        want = shape.get(k)
        if want is None:
            raise bad(k, v, f"unknown key (known: {', '.join(shape)})")
        if v is None and k in ("order", "seed"):
            continue
        ok = (_is_num(v) if want == "num" else
              isinstance(v, list) and all(isinstance(x, str) for x in v) if want == "names" else
              isinstance(v, want) and not isinstance(v, bool))
        if not ok:
            raise bad(k, v, {"num": "must be a finite number", "names": "must be a list of names"}.get(
                want, f"must be a JSON {getattr(want, '__name__', want)}"))
    _check_sources(doc.get("sources", {}), bad)
    _check_maps(doc.get("maps", {}), bad)
    _check_record(doc.get("record"), bad)
    return doc


def _check_sources(sources: dict, bad) -> None:
    """Every source carried inline, of a type an archive holds: an archive names no file."""
    for target, spec in sources.items():
        k = f'sources."{target}"'
        if not isinstance(spec, dict):
            raise bad(k, spec, "must be a JSON object")
        if "file" in spec or spec.get("type") == "csv":
            # the path is neither followed nor shown: archives carry their tables inline
            raise bad(f"{k}.file", "", "a source in an archive is a table, never a file")
        if spec.get("type") not in SOURCE_TYPES_IN_ARCHIVE:
            raise bad(f"{k}.type", spec.get("type"), f"must be one of {', '.join(SOURCE_TYPES_IN_ARCHIVE)}")
        for kk, v in spec.items():
            if not _is_value(v):
                raise bad(f"{k}.{kk}", v, "must be a number, a string or a list of them")


def _check_maps(maps: dict, bad) -> None:
    """Every map entry an FMU variable's name with a finite factor (not 0) and offset."""
    for comp, entries in maps.items():
        if not isinstance(entries, dict):
            raise bad(f"maps.{comp}", entries, "must be a JSON object")
        for contract, m in entries.items():
            k = f"maps.{comp}.{contract}"
            if not isinstance(m, dict) or not isinstance(m.get("name"), str):
                raise bad(k, m, "must be an object with the FMU's variable name")
            for kk in ("factor", "offset"):
                if kk in m and not _is_num(m[kk]):
                    raise bad(f"{k}.{kk}", m[kk], "must be a finite number")
            if m.get("factor", 1.0) == 0:
                raise bad(f"{k}.factor", 0, "must not be 0")
            if m.get("unit") is not None and not isinstance(m["unit"], str):
                raise bad(f"{k}.unit", m["unit"], "must be a unit name")
            unknown = set(m) - {"name", "factor", "offset", "unit"}
            if unknown:
                raise bad(k, sorted(unknown), "unknown keys (known: name, factor, offset, unit)")


def _check_record(rec, bad) -> None:
    if rec is None:
        return
    if set(rec) - {"variables", "decimation"}:
        raise bad("record", sorted(rec), "keys must be variables and decimation")
    if not isinstance(rec.get("variables", []), list) or not all(isinstance(x, str) for x in rec.get("variables", [])):
        raise bad("record.variables", rec.get("variables"), "must be a list of 'component.variable'")
    dec = rec.get("decimation", 1)
    if isinstance(dec, bool) or not isinstance(dec, int):
        raise bad("record.decimation", dec, "must be an integer")


def number_attr(el, attr: str, path, where: str, default=None):
    """An xs:double attribute as a finite float (default when absent)."""
    raw = el.get(attr) if el is not None else None
    if raw is None:
        return default
    try:
        v = float(raw)
    except ValueError:
        raise ScenarioError(path, f"{where}@{attr}", raw, "must be a number") from None
    if not math.isfinite(v):
        raise ScenarioError(path, f"{where}@{attr}", raw, "must be finite")
    return v
