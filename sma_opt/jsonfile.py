"""Reading a user's JSON file with every failure a named error (the file, and what is wrong with it)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_json(path: str | Path, error: type[Exception], kind: str) -> Any:
    """The parsed JSON of ``path``; a missing, unreadable, non-UTF-8, malformed or too deeply nested file raises
    ``error`` naming the file (``kind``, e.g. ``"protocol file"``, in the messages without a field)."""
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{kind} '{path}' does not exist") from None
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None
    except UnicodeDecodeError as exc:
        raise error(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except RecursionError:
        raise error(f"{path}: JSON nested too deeply") from None
    except OSError as exc:
        raise error(f"{kind} '{path}' cannot be read ({exc.strerror or exc})") from None
