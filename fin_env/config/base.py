"""The base of every config model, the one error type configuration raises, and the one way a YAML file is read."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError

__all__ = ["ConfigError", "StrictModel", "format_validation_error", "read_yaml", "require_mapping"]


class ConfigError(ValueError):
    """A configuration file or value was rejected; the message names the source, the field and the value."""


class StrictModel(BaseModel):
    """Base for every config model: unknown keys are errors, values are frozen after validation."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def format_validation_error(source: str, exc: ValidationError) -> str:
    """One message naming every rejected field, its value and the rule."""
    lines = []
    for err in exc.errors():
        loc = ".".join(str(part) for part in err["loc"]) or "<root>"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            lines.append(f"{loc}: unknown field")
        elif err["type"] == "missing":
            lines.append(f"{loc}: required field is missing")
        else:
            lines.append(f"{loc}: {msg} (got {err.get('input')!r})")
    return f"{source}: invalid configuration: " + "; ".join(lines)


def read_yaml(path: str | Path) -> Any:
    """``yaml.safe_load`` of a file a user handed in, every failure one ``ConfigError`` line naming the file.

    A syntax error names the line and column (``file:line:column``) and the problem as PyYAML states it; a file
    that is not UTF-8 text or cannot be read says so. The caller checks that the file exists (with its own words).

    Raises:
        ConfigError: ``<file>[:line:column]: <what is wrong>``.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{path}: not a UTF-8 text file (byte {exc.start}: {exc.reason})") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        return yaml.safe_load(text)
    except yaml.MarkedYAMLError as exc:
        mark, context = exc.problem_mark or exc.context_mark, exc.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark is not None else str(path)
        problem = exc.problem or exc.context or "syntax error"
        if exc.problem and exc.context and context is not None:  # e.g. where an unclosed bracket was opened
            problem += f" ({exc.context} started at line {context.line + 1}, column {context.column + 1})"
        raise ConfigError(f"{where}: not valid YAML: {problem}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {' '.join(str(exc).split())}") from None


def require_mapping(data: Any, source: str | Path, what: str) -> dict[str, Any]:
    """``data`` if it is a mapping, else a ``ConfigError`` naming ``source`` and what it must hold."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {what} must be a mapping of fields, got {type(data).__name__}")
    return data
