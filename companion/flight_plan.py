"""What ``companion run`` flies: a mission and a vehicle, nothing of a simulated world.

A flight-plan file holds ``name``, ``description``, ``vehicle`` (a vehicle file, relative to the plan)
and ``mission`` (the same mission block a scenario has). A scenario file (with ``world``, ``start``,
``sim``: what the simulator needs) is accepted too: it is validated as a scenario and only its
vehicle and mission are used. ``companion run --vehicle FILE`` names or overrides the vehicle.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from companion.config import ConfigError, Mission, Vehicle, _Model, load_scenario, load_vehicle, parse_model, read_yaml

SIMULATION_KEYS = ("world", "start", "sim")  # a file with any of these is a scenario


class FlightPlanFile(_Model):
    name: str
    description: str = ""
    vehicle: str | None = None  # relative to the plan; or --vehicle
    mission: Mission


@dataclass(frozen=True)
class FlightPlan:
    name: str
    mission: Mission
    vehicle: Vehicle
    source: Path


def load_flight_plan(path: str | Path, vehicle_path: str | Path | None = None) -> FlightPlan:
    """Load a flight plan (or a scenario's vehicle and mission). Raises :class:`ConfigError` with
    ``FILE: FIELD: what is wrong``."""
    path = Path(path)
    data = read_yaml(path)
    if isinstance(data, dict) and any(k in data for k in SIMULATION_KEYS):
        if vehicle_path is None:
            scenario, vehicle = load_scenario(path)
            return FlightPlan(scenario.name, scenario.mission, vehicle, path)
        scenario, _ = load_scenario(path)
        return FlightPlan(scenario.name, scenario.mission, load_vehicle(Path(vehicle_path)), path)
    plan = parse_model(FlightPlanFile, data, str(path))
    if vehicle_path is not None:
        vpath = Path(vehicle_path)
    elif plan.vehicle is not None:
        vpath = (path.parent / plan.vehicle) if not Path(plan.vehicle).is_absolute() else Path(plan.vehicle)
    else:
        raise ConfigError(f"{path}: vehicle: no vehicle file named (give `vehicle:` in the plan or --vehicle FILE)")
    if not vpath.is_file():
        raise ConfigError(f"{path}: vehicle: file not found: {vpath}")
    return FlightPlan(plan.name, plan.mission, load_vehicle(vpath), path)
