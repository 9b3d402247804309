"""fin-env: a pectoral-fin UUV (NRL two-fin test vehicle) as a Gymnasium environment for learned fin control."""

from fin_env.config import ConfigError, VehicleConfig, builtin_vehicles, load_vehicle

__version__ = "0.1.0"

__all__ = ["ConfigError", "VehicleConfig", "__version__", "builtin_vehicles", "load_vehicle"]
