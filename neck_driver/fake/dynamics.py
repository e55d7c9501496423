"""The dynamics models a servo can run, by name: ``ideal`` (the default) and ``motor``.

``ideal`` follows the profile exactly (closed form; exact tests, predicted arrivals to
rounding). ``motor`` runs the firmware's PID on a DC motor, gearbox and load, with the
supply's sag, hard stops with compliance and heat (``motor``, constants in ``plant``).
A name outside ``MODELS`` is a ``ValueError`` naming the allowed ones.
"""

from __future__ import annotations

from neck_driver.control_table import ModelInfo
from neck_driver.fake.ideal import IdealDynamics
from neck_driver.fake.model import Dynamics
from neck_driver.fake.motor import MotorDynamics
from neck_driver.fake.plant import Load, Supply, load_by_name, spec_for

MODELS = ("ideal", "motor")


def check_name(name: str) -> str:
    if name not in MODELS:
        raise ValueError(f"dynamics {name!r} unknown; choose one of {', '.join(MODELS)}")
    return name


def make_dynamics(name: str, info: ModelInfo, x: float, lo: float, hi: float, *,
                  overload_time: float, temperature: int, load: str | Load,
                  supply: Supply | None) -> Dynamics:
    """The model ``name`` for a servo of ``info``, horn at servo tick ``x`` between stops
    ``lo`` and ``hi``. ``load`` and ``supply`` shape the motor model; the ideal one only
    reports ``supply``'s voltage (default 12.0 V, the table's Present Input Voltage)."""
    check_name(name)
    if name == "motor":
        return MotorDynamics(spec_for(info.name), x, lo, hi, load=load_by_name(load),
                             supply=supply or Supply(), overload_time=overload_time,
                             temperature=temperature, current_sensing=info.has_current)
    load_by_name(load)   # a bad name is an error whatever the model
    volts = supply.volts if supply is not None else info.nominal_voltage / 10
    return IdealDynamics(x, lo, hi, overload_time=overload_time, temperature=temperature,
                         voltage=round(volts * 10))
