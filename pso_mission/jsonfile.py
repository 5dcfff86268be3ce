"""Reading a JSON file with one-line errors that name the file and the fix."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .errors import FileFormatError, InputError

__all__ = ["read_json_file", "dumps_readable"]

#: Keys whose values :func:`dumps_readable` writes on one line: bulk geometry (a plan's
#: obstacles, a trajectory's points, a DEM grid) that nobody reads number by number.
BULK_KEYS = frozenset({"obstacles", "path_enu", "terrain", "region_enu", "corner_radius_m"})


def read_json_file(path: str | Path, what: str) -> Any:
    """The parsed content of ``path``; ``what`` names the file in errors ("report file")."""
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{what} {path} does not exist: check the path") from None
    except UnicodeDecodeError as exc:
        raise FileFormatError(f"{what} {path} is not UTF-8 text: {exc.reason}") from exc
    except json.JSONDecodeError as exc:
        raise FileFormatError(f"{what} {path} is not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    except OSError as exc:
        raise InputError(f"cannot read {what} {path}: {exc.strerror}") from exc


def dumps_readable(data: Any, *, indent: int = 2, bulk_keys=BULK_KEYS) -> str:
    """``data`` as JSON text indented for people, except the values under ``bulk_keys``,
    each written compactly on one line (an indented obstacle list puts every coordinate
    on its own line: 5-6 times the bytes and the time). Same JSON value as ``json.dumps``;
    a non-finite number raises ValueError.

    >>> print(dumps_readable({"a": 1, "obstacles": [{"type": "circle", "center": [0.5, 1.0]}]}))
    {
      "a": 1,
      "obstacles": [{"type":"circle","center":[0.5,1.0]}]
    }
    """
    bulk: list[str] = []

    def strip(value: Any) -> Any:
        if isinstance(value, dict):
            out = {}
            for key, item in value.items():
                if key in bulk_keys and isinstance(item, (list, dict)):
                    bulk.append(json.dumps(item, separators=(",", ":"), allow_nan=False))
                    out[key] = f"\0bulk{len(bulk) - 1}\0"
                else:
                    out[key] = strip(item)
            return out
        if isinstance(value, (list, tuple)):
            return [strip(item) for item in value]
        return value

    text = json.dumps(strip(data), indent=indent, allow_nan=False)
    if not bulk:
        return text
    import re

    return re.sub(r'"\\u0000bulk(\d+)\\u0000"', lambda m: bulk[int(m.group(1))], text)
