"""The serialised FMU state of our Python FMUs (components/fmi/state_format.py, docs/fmi-rules.md)."""
from __future__ import annotations

import hashlib
import math
import struct

import numpy as np
import pytest

from components.fmi.state_format import StateFormatError, decode, encode

GUID = "{12345678-0000-0000-0000-000000000000}"


def _same(a, b) -> bool:
    """Equal in value, type and bits (NaN included)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    if isinstance(a, (float, np.generic)):
        return np.asarray(a).tobytes() == np.asarray(b).tobytes()
    return a == b


STATE = {
    "floats": [0.1, -0.0, 5e-324, 1.7976931348623157e308, math.nan, math.inf, -math.inf],
    "ints": [0, -1, 2**64 - 1, 2**127 + 3],  # xoshiro words, 128-bit PCG state
    "tuple": (1, (2.5, "x"), None, True),
    "arrays": {"f8": np.array([[1.0, math.nan], [-0.0, 3.0]]), "i4": np.arange(6, dtype="<i4").reshape(2, 3),
               "u8": np.array([2**64 - 1], dtype=np.uint64), "b": np.array([True, False]),
               "empty": np.zeros((0, 4)), "c16": np.array([1 + 2j])},
    "scalars": [np.float64(0.1), np.int64(-7), np.bool_(True), np.float32(1.5)],
    "generator": np.random.default_rng(5).bit_generator.state,  # numpy's plain dict
}


def test_round_trip_is_bit_identical():
    assert _same(decode(GUID, encode(GUID, STATE)), STATE)


def test_the_bytes_are_deterministic():
    assert encode(GUID, STATE) == encode(GUID, STATE)


@pytest.mark.parametrize("value", [np.array([None, 1], dtype=object), np.array(["a"]), object(), {1: 2},
                                   {"$tuple": 1}, b"raw"])
def test_what_is_not_plain_data_is_not_written(value):
    with pytest.raises(TypeError):
        encode(GUID, {"x": value})


def _envelope(payload: bytes, guid: str = GUID, version: int = 1) -> bytes:
    g = guid.encode()
    body = struct.pack("<8sHH", b"SLFMSTAT", version, len(g)) + g + struct.pack("<Q", len(payload)) + payload
    return body + hashlib.sha256(body).digest()


GOOD = encode(GUID, {"a": [1.0, 2.0]})


@pytest.mark.parametrize("data, why", [
    (b"", "too short"),
    (GOOD[:-1], "length mismatch"),
    (GOOD + b"\0", "length mismatch"),
    (GOOD[:-40] + bytes([GOOD[-40] ^ 1]) + GOOD[-39:], "checksum"),
    (b"XLFMSTAT" + GOOD[8:], "not a serialised state"),
    (_envelope(b"{}", version=2), "version 2"),
    (_envelope(b"{}", guid="{other}"), "another FMU"),
    (_envelope(b"\x80\x04\x95"), "not our JSON"),
    (_envelope(b'{"a": NaN}'), "not our JSON"),
    (_envelope(b'{"a": {"$pickle": "x"}}'), "unknown tag"),
    (_envelope(b'{"a": {"$array": {"dtype": "|O", "shape": [1], "data": ""}}}'), "not a numeric"),
    (_envelope(b'{"a": {"$array": {"dtype": "[(\\"x\\", \\"<f8\\")]", "shape": [0], "data": ""}}}'),
     "not a numeric"),
    (_envelope(b'{"a": {"$array": {"dtype": "<f99", "shape": [0], "data": ""}}}'), "not a numeric"),
    (_envelope(b'{"a": {"$array": {"dtype": "<f8", "shape": [2], "data": "AAAAAAAAAAA="}}}'), "bytes of data"),
    (_envelope(b'{"a": {"$array": {"dtype": "<f8", "shape": [-1], "data": ""}}}'), "shape"),
    (_envelope(b'{"a": {"$tuple": [1], "b": 2}}'), "other keys"),
    (_envelope(b"[" * 100000 + b"]" * 100000), "not our JSON"),
])
def test_foreign_or_damaged_bytes_are_refused_with_the_reason(data, why):
    with pytest.raises(StateFormatError, match=why):
        decode(GUID, data)
