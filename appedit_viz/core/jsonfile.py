"""Reading a JSON file the user named, with one-line errors that name it."""

from __future__ import annotations

import json
import os
from pathlib import Path

from appedit_viz.core.errors import InputError


def read_json(path: str | os.PathLike, unreadable: str, missing: str | None = None) -> object:
    """The parsed file; ``InputError(f"{unreadable} ({reason})", path)`` if it cannot be
    read or parsed, ``InputError(missing, path)`` if it does not exist (when given)."""
    p = Path(path)
    try:
        return json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError as err:
        raise InputError(missing or f"{unreadable} ({err})", p) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{unreadable} ({err})", p) from None
