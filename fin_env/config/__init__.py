"""Validated configuration (pydantic, ``extra="forbid"``, units in every field description).

``vehicle``: the vehicle description and its YAML loading. Further modules hold the sensor, EKF and degradation
models. Code below this package receives typed, frozen objects and never re-checks them.
"""

from fin_env.config.base import ConfigError, StrictModel, format_validation_error, read_yaml, require_mapping
from fin_env.config.sensing import (
    AccelerometerConfig,
    CompassConfig,
    DeadReckoningConfig,
    DepthSensorConfig,
    EKFConfig,
    ExcitationConfig,
    GyroConfig,
    InsConfig,
    SensorsConfig,
)
from fin_env.config.vehicle import (
    KINEMATICS_SET_NAMES,
    AddedMass,
    AnalyticKinematicsSet,
    Damping,
    FinModel,
    FinMount,
    Hull,
    Integration,
    KinematicsSets,
    TabulatedKinematicsSet,
    Tail,
    Tails,
    VehicleConfig,
    WaterProperties,
    builtin_vehicles,
    load_vehicle,
)

__all__ = [
    "read_yaml",
    "require_mapping",
    "KINEMATICS_SET_NAMES",
    "AddedMass",
    "AnalyticKinematicsSet",
    "ConfigError",
    "Damping",
    "FinModel",
    "FinMount",
    "Hull",
    "Integration",
    "KinematicsSets",
    "StrictModel",
    "TabulatedKinematicsSet",
    "Tail",
    "Tails",
    "VehicleConfig",
    "WaterProperties",
    "builtin_vehicles",
    "format_validation_error",
    "load_vehicle",
    "AccelerometerConfig",
    "CompassConfig",
    "DeadReckoningConfig",
    "DepthSensorConfig",
    "EKFConfig",
    "ExcitationConfig",
    "GyroConfig",
    "InsConfig",
    "SensorsConfig",
]
