"""A small TOML writer for the tests (the standard library reads TOML but does not write it).

Covers what scenes use: tables of scalars, arrays and inline tables; floats
including nan and +-inf; any string. Not a general serializer: top-level
non-table values come first, each table becomes a ``[header]`` and deeper
tables are written inline.
"""
import json
import math
import re

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def key(k):
    """A bare key where TOML allows one, else a quoted string."""
    k = str(k)
    return k if _BARE.match(k) else string(k)


def string(s):
    """A TOML basic string (JSON's escapes are valid TOML escapes)."""
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def value(v):
    """A value in TOML's inline syntax."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return string(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def dumps(doc):
    """The document (a dict) as TOML text."""
    lines = [f"{key(k)} = {value(v)}" for k, v in doc.items() if not isinstance(v, dict)]
    for k, table in doc.items():
        if isinstance(table, dict):
            lines.append(f"\n[{key(k)}]")
            lines += [f"{key(j)} = {value(v)}" for j, v in table.items()]
    return "\n".join(lines) + "\n"
