"""The byte format of a serialised FMU state (fmi2SerializeFMUstate) of our Python FMUs.

The bytes come from the host, so reading them must never run code and must
refuse anything this FMU did not write.  Layout (little-endian)::

    magic      8 bytes   b"SLFMSTAT"
    version    uint16    FORMAT_VERSION
    guid_len   uint16    then guid_len bytes: the FMU's GUID, UTF-8
    length     uint64    then length bytes: the payload
    sha256     32 bytes  over everything before it

The payload is UTF-8 JSON of dicts (string keys), lists, strings, ints,
bools, None and finite floats, plus tagged objects for what JSON lacks:
``{"$tuple": [...]}``, ``{"$float": "nan" | "inf" | "-inf"}`` and
``{"$array": {"dtype": "<f8", "shape": [...], "data": base64}}`` for numpy
arrays and numpy scalars (shape ``[]``) of numeric or boolean dtype only.
Floats go through ``repr``, which round-trips exactly, and arrays as their
raw bytes: a restored state is bit-identical to the saved one.  The checksum
catches accidents (truncation, bit rot), not malice: a crafted payload with a
valid checksum still decodes to plain data, which the FMU then validates.
"""
from __future__ import annotations

import base64
import hashlib
import json
import math
import re
import struct

import numpy as np

MAGIC = b"SLFMSTAT"
FORMAT_VERSION = 1
_HEAD = struct.Struct("<8sHH")
_LEN = struct.Struct("<Q")
_DIGEST = 32
_ARRAY_KINDS = "biufc"  # bool, signed, unsigned, float, complex: never object, string or void
_MAX_DIMS = 32
_DTYPE = re.compile(r"[<>|][biufc][0-9]{1,2}")


class StateFormatError(ValueError):
    """Bytes that are not a state this FMU wrote; the message says why."""


def encode(guid: str, state) -> bytes:
    payload = json.dumps(_to_json(state, "state"), separators=(",", ":"), allow_nan=False).encode()
    g = guid.encode()
    body = _HEAD.pack(MAGIC, FORMAT_VERSION, len(g)) + g + _LEN.pack(len(payload)) + payload
    return body + hashlib.sha256(body).digest()


def decode(guid: str, data: bytes):
    """The state in ``data``; StateFormatError unless it is intact, of this format and of ``guid``."""
    data = bytes(data)
    n = len(data)
    if n < _HEAD.size + _LEN.size + _DIGEST:
        raise StateFormatError(f"{n} bytes is too short for a serialised state")
    magic, version, glen = _HEAD.unpack_from(data)
    if magic != MAGIC:
        raise StateFormatError(f"not a serialised state of ours (starts with {data[:8]!r})")
    if version != FORMAT_VERSION:
        raise StateFormatError(f"state format version {version}, this FMU reads version {FORMAT_VERSION}")
    pos = _HEAD.size + glen
    if pos + _LEN.size + _DIGEST > n:
        raise StateFormatError(f"truncated: {n} bytes, the GUID field alone says {glen}")
    theirs = data[_HEAD.size:pos].decode("utf-8", "replace")
    (length,) = _LEN.unpack_from(data, pos)
    pos += _LEN.size
    if pos + length + _DIGEST != n:
        raise StateFormatError(f"length mismatch: the header says a {length}-byte payload, "
                               f"{n - pos - _DIGEST} bytes follow (truncated or padded)")
    if hashlib.sha256(data[:-_DIGEST]).digest() != data[-_DIGEST:]:
        raise StateFormatError("checksum mismatch: the bytes were altered")
    if theirs != guid:
        raise StateFormatError(f"a state of another FMU (GUID {theirs}, this FMU is {guid})")
    try:
        tree = json.loads(data[pos:pos + length].decode("utf-8"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise StateFormatError(f"payload is not our JSON: {exc}") from None
    try:
        return _from_json(tree, "state")
    except RecursionError:
        raise StateFormatError("payload nests too deeply") from None


def _no_constant(name: str):
    raise ValueError(f"{name} is not allowed")


def _to_json(x, path: str):
    if x is None or isinstance(x, (bool, str)):
        return x
    if isinstance(x, int) and not isinstance(x, np.integer):
        return x
    if isinstance(x, float) and type(x) is float:
        return x if math.isfinite(x) else {"$float": repr(x)}
    if isinstance(x, (np.ndarray, np.generic)):
        a = np.asarray(x)
        if a.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"{path}: numpy dtype {a.dtype} cannot be serialised")
        shape = list(a.shape) if isinstance(x, np.ndarray) else None
        return {"$array": {"dtype": a.dtype.str, "shape": shape,
                           "data": base64.b64encode(np.ascontiguousarray(a).tobytes()).decode()}}
    if isinstance(x, tuple):
        return {"$tuple": [_to_json(v, f"{path}[{i}]") for i, v in enumerate(x)]}
    if isinstance(x, list):
        return [_to_json(v, f"{path}[{i}]") for i, v in enumerate(x)]
    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            if not isinstance(k, str) or k.startswith("$"):
                raise TypeError(f"{path}: key {k!r} cannot be serialised (string keys not starting with $)")
            out[k] = _to_json(v, f"{path}.{k}")
        return out
    raise TypeError(f"{path}: a {type(x).__name__} cannot be serialised")


def _from_json(x, path: str):
    if isinstance(x, list):
        return [_from_json(v, f"{path}[{i}]") for i, v in enumerate(x)]
    if not isinstance(x, dict):
        return x
    tags = [k for k in x if k.startswith("$")]
    if not tags:
        return {k: _from_json(v, f"{path}.{k}") for k, v in x.items()}
    if len(x) != 1:
        raise StateFormatError(f"{path}: a tagged object has other keys: {sorted(x)[:4]}")
    tag, body = tags[0], x[tags[0]]
    if tag == "$tuple" and isinstance(body, list):
        return tuple(_from_json(v, f"{path}[{i}]") for i, v in enumerate(body))
    if tag == "$float" and body in ("nan", "inf", "-inf"):
        return float(body)
    if tag == "$array" and isinstance(body, dict):
        return _array(body, path)
    raise StateFormatError(f"{path}: unknown tag {tag!r}")


def _array(body: dict, path: str):
    if set(body) != {"dtype", "shape", "data"}:
        raise StateFormatError(f"{path}: an array needs exactly dtype, shape and data")
    dtype, shape, data = body["dtype"], body["shape"], body["data"]
    # only the plain form numpy writes ("<f8", "|b1"): nothing else reaches its parser
    try:
        dt = np.dtype(dtype) if isinstance(dtype, str) and _DTYPE.fullmatch(dtype) else None
    except TypeError:  # a size numpy does not have ("<f99")
        dt = None
    if dt is None or dt.kind not in _ARRAY_KINDS or dt.str != dtype:
        raise StateFormatError(f"{path}: dtype {dtype!r} is not a numeric numpy dtype")
    scalar = shape is None
    dims = [] if scalar else shape
    if (not isinstance(dims, list) or len(dims) > _MAX_DIMS
            or not all(isinstance(d, int) and not isinstance(d, bool) and d >= 0 for d in dims)):
        raise StateFormatError(f"{path}: shape {shape!r} is not a list of sizes")
    if not isinstance(data, str):
        raise StateFormatError(f"{path}: array data is not a base64 string")
    try:
        raw = base64.b64decode(data, validate=True)
    except ValueError:
        raise StateFormatError(f"{path}: array data is not valid base64") from None
    if len(raw) != math.prod(dims) * dt.itemsize:
        raise StateFormatError(f"{path}: {len(raw)} bytes of data for shape {dims} of {dtype}")
    a = np.frombuffer(raw, dtype=dt).reshape(dims).copy()
    return a[()] if scalar else a
