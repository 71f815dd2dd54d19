"""JSON files and lines: numpy values made plain, never a bare NaN (JSON has none)."""
import json
import math
from pathlib import Path

import numpy as np


def jsonable(v):
    """``v`` with numpy values as Python ones and non-finite floats as None (JSON has no NaN)."""
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating, float)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def write_json(path, data):
    """Write ``data`` as indented JSON (numpy values converted, non-finite -> null)."""
    Path(path).write_text(json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")


def write_report(stage, report):
    """Write ``report.json`` into the output folder ``stage``, its ``files`` key listing every file there
    (hidden ones aside, report.json included); returns that list."""
    stage = Path(stage)
    report["files"] = sorted([p.name for p in stage.iterdir() if not p.name.startswith(".")] + ["report.json"])
    write_json(stage / "report.json", report)
    return report["files"]


def json_line(row):
    """One JSON object on one line; a non-finite number is written as null."""
    return json.dumps(jsonable(row), allow_nan=False)
