"""fin-env: a pectoral-fin UUV (NRL two-fin test vehicle) as a Gymnasium environment for learned fin control."""

from fin_env.config import ConfigError, VehicleConfig, builtin_vehicles, load_vehicle
from fin_env.envs import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "ConfigError", "VehicleConfig", "__version__", "builtin_vehicles", "load_vehicle"]
