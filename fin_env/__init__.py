"""fin-env: a pectoral-fin UUV (NRL two-fin test vehicle) as a Gymnasium environment for learned fin control.

Importing ``fin_env`` sets ``OMP_WAIT_POLICY=PASSIVE`` unless the variable is already set: idle OpenMP workers then
sleep instead of spinning. numba's parallel kernels and torch each run an OpenMP pool; with spinning workers, two
training processes on a 2-core machine ran at a few hundred env-steps/s each, against 7 000 to 10 000 each with
sleeping workers (PPO, 16 native envs). It takes effect for OpenMP runtimes loaded after the import (import
``fin_env`` before ``torch``, as the ``fin-env`` command does), and changes nothing for a user who set the variable.
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from fin_env.config import ConfigError, VehicleConfig, builtin_vehicles, load_vehicle
from fin_env.envs import ENV_IDS, register_envs

__version__ = "0.1.0"

register_envs()

__all__ = ["ENV_IDS", "ConfigError", "VehicleConfig", "__version__", "builtin_vehicles", "load_vehicle"]
