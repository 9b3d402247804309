"""Vehicles as validated data: built-ins, user files, and errors that name the field or line."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from fin_env.config import ConfigError, builtin_vehicles, load_vehicle
from fin_env.config.vehicle import VEHICLE_DIR


def test_builtin_vehicles_load_and_share_one_hull() -> None:
    assert {"two_fin", "four_fin"} <= set(builtin_vehicles())
    two, four = load_vehicle("two_fin"), load_vehicle("four_fin")
    assert two.hull.mass_kg == 0.998 and (two.hull.length_m, two.hull.beam_m, two.hull.height_m) == (0.33, 0.178, 0.033)
    assert two.fin_model.fin_names == ("left", "right")
    assert four.fin_model.fin_names == ("front_left", "front_right", "rear_left", "rear_right")
    assert four.hull == two.hull and four.damping == two.damping and four.munk_scale == two.munk_scale
    assert two.substeps_per_cycle == 40 and two.fin_model.cycle_s == pytest.approx(0.4)


def user_file(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "vehicle.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def two_fin_data() -> dict:
    return yaml.safe_load((VEHICLE_DIR / "two_fin.yaml").read_text())


def test_user_yaml_loads(tmp_path: Path) -> None:
    data = two_fin_data()
    data["name"] = "mine"
    data["hull"]["mass_kg"] = 1.2
    vehicle = load_vehicle(user_file(tmp_path, data))
    assert vehicle.name == "mine" and vehicle.hull.mass_kg == 1.2


def test_unknown_key_is_one_error_naming_it(tmp_path: Path) -> None:
    data = two_fin_data()
    data["hull"]["colour"] = "yellow"
    with pytest.raises(ConfigError, match=r"hull\.colour: unknown field"):
        load_vehicle(user_file(tmp_path, data))


def test_negative_mass_is_rejected_with_field_and_value(tmp_path: Path) -> None:
    data = two_fin_data()
    data["hull"]["mass_kg"] = -1.0
    with pytest.raises(ConfigError, match=r"hull\.mass_kg: .*greater than 0.*-1\.0"):
        load_vehicle(user_file(tmp_path, data))


def test_positive_damping_is_rejected(tmp_path: Path) -> None:
    data = two_fin_data()
    data["damping"]["X_uu"] = 0.48
    with pytest.raises(ConfigError, match=r"damping\.X_uu"):
        load_vehicle(user_file(tmp_path, data))


def test_dt_must_divide_the_cycle(tmp_path: Path) -> None:
    data = two_fin_data()
    data["integration"]["dt_s"] = 0.03
    with pytest.raises(ConfigError, match="dt_s"):
        load_vehicle(user_file(tmp_path, data))


@pytest.mark.parametrize(
    ("csv_text", "pattern"),
    [
        ("phase,fx_n,fz_n\n0.0,0.1,0\n0.25,0.1\n", r"thrust\.csv:3: expected 3 values, got 2"),
        ("phase,fx_n,fz_n\n0.0,0.1,0\n0.25,abc,0\n", r"thrust\.csv:3: not a number"),
        ("phase,fx_n,fz_n\n0.0,0.1,0\n1.5,0.1,0\n", r"thrust\.csv:3: phase 1\.5 must be in \[0, 1\)"),
        ("phase,thrust\n0.0,0.1\n", r"thrust\.csv:1: header must be"),
        ("phase,fx_n,fz_n\n0.0,0.1,0\n0.5,0.1,0\n", r"at least 4"),
    ],
)
def test_malformed_force_csv_names_the_line(tmp_path: Path, csv_text: str, pattern: str) -> None:
    (tmp_path / "thrust.csv").write_text(csv_text)
    data = {"base": "two_fin", "fin_model": {"kinematics_sets": {"max_thrust": {"path": "thrust.csv"}}}}
    with pytest.raises(ConfigError, match=pattern) as info:
        load_vehicle(user_file(tmp_path, data))
    assert str(info.value).count("thrust.csv") >= 1
    assert "kinematics_sets.max_thrust" in str(info.value)


def test_missing_file_and_unknown_name() -> None:
    with pytest.raises(ConfigError, match="does not exist"):
        load_vehicle("nowhere/vehicle.yaml")
    with pytest.raises(ConfigError, match=r"unknown vehicle 'three_fin'.*two_fin"):
        load_vehicle("three_fin")


def test_overrides_validate_too() -> None:
    with pytest.raises(ConfigError, match="munk_scale"):
        load_vehicle("two_fin", munk_scale=-0.5)
    assert load_vehicle("two_fin", munk_scale=0.0).munk_scale == 0.0
