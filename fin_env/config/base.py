"""The base of every config model and the one error type configuration raises."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, ValidationError

__all__ = ["ConfigError", "StrictModel", "format_validation_error"]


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
