"""TOML values as text, for the files the master writes (the scenarios of
``slfm conform`` and ``slfm export-fmu``): one writer, read back by tomllib
to the same values."""
from __future__ import annotations

import json
import math


def toml_key(name: str) -> str:
    """A bare key where TOML allows one, else a quoted one."""
    return name if name.replace("_", "a").replace("-", "a").isalnum() else json.dumps(name)


def toml_value(v) -> str:
    """A value in TOML (numbers, booleans, strings, lists, inline tables)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return repr(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items() if x is not None) + " }"
    raise TypeError(type(v))
