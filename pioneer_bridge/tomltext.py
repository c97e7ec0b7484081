"""Writing TOML: the few value kinds this project writes (a configuration's shape table read
back through the world loader, a tuned controller file). Reading is `tomllib`'s."""

from __future__ import annotations

import json
import math
import re
from typing import Any

__all__ = ["toml_key", "toml_value"]


def toml_key(key: str) -> str:
    """A bare key when TOML allows one, else a quoted one."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def toml_value(value: Any) -> str:
    """A boolean, number, string or (nested) array as TOML; TypeError for anything else.
    Non-finite numbers are written as TOML's inf and nan."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value) if math.isfinite(value) else str(value)
    if isinstance(value, str):
        return json.dumps(value)  # JSON's escapes are valid in a TOML basic string
    if isinstance(value, list | tuple):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")
