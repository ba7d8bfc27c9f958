"""JSON that every reader parses: NaN and infinity written as ``null`` (``json.dumps`` would
write ``NaN``/``Infinity``, which is not JSON), numpy scalars and arrays as numbers and lists."""

from __future__ import annotations

import json
import math


def jsonable(obj):
    """``obj`` with every non-finite float replaced by None, numpy values by Python ones, tuples by
    lists and anything else unknown by its ``str``."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):  # numpy scalars and arrays
        return jsonable(obj.tolist())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    return str(obj)


def to_json(obj, **kw) -> str:
    """``json.dumps`` of :func:`jsonable` ``(obj)``, refusing any NaN left (``allow_nan=False``)."""
    return json.dumps(jsonable(obj), allow_nan=False, **kw)
