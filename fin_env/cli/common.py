"""What every ``fin-env`` sub-command shares: the output (a table or one JSON object) and the argument types.

The argument types keep their leading underscore: argparse names a type function in its error message
("invalid _positive_float value: 'x'"), which the CLI's error contract shows the user.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from fin_env.config import VehicleConfig, builtin_vehicles, load_vehicle

__all__ = ["_membership", "_positive_float", "_positive_int", "add_common", "emit", "json_safe", "vehicle_arg"]


def json_safe(value: Any) -> Any:
    """NaN/inf (a metric the run could not measure) become null, so the output is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def emit(args: argparse.Namespace, result: dict[str, Any], title: str) -> None:
    """Print ``result`` as one JSON object (``--json``) or as a table under ``title``."""
    if args.json:
        print(json.dumps(json_safe(result)))
        return
    print(title)
    width = max(len(k) for k in result) if result else 0
    for key, value in result.items():
        shown = f"{value:.4f}" if isinstance(value, float) else str(value)
        print(f"  {key:<{width}}  {shown}")


def vehicle_arg(args: argparse.Namespace) -> VehicleConfig:
    """The vehicle of ``--vehicle`` (a built-in name or a YAML path)."""
    return load_vehicle(args.vehicle)


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number > 0, got {text}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a whole number > 0, got {text}")
    return value


def _membership(text: str) -> float:
    value = float(text)
    if not -1.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"a membership must be in [-1, 1], got {text}")
    return value


def add_common(p: argparse.ArgumentParser, *, vehicle: bool = True, out: bool = True) -> None:
    """The options most sub-commands take: ``--vehicle``, ``--json`` and ``--out``."""
    if vehicle:
        p.add_argument("--vehicle", default="two_fin", help=f"built-in vehicle {builtin_vehicles()} or a YAML path")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    if out:
        p.add_argument("--out", metavar="DIR", help="write figures (PNG) and time series (CSV) here")
