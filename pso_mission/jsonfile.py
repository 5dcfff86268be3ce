"""Reading a JSON file with one-line errors that name the file and the fix."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .errors import FileFormatError, InputError

__all__ = ["read_json_file"]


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
