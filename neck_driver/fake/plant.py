"""The physical constants of the motor model: motor and gearbox per servo model, loads.

Data-sheet numbers come from the ROBOTIS e-manual specification tables (XL430-W250:
emanual.robotis.com/docs/en/dxl/x/xl430-w250/#specifications, XM430-W350 and XM430-W210:
.../dxl/x/xm430-w350/ and .../dxl/x/xm430-w210/): gear ratio, stall torque and stall
current at a voltage, no-load speed at a voltage, standby current, backlash. The motor
constants are fitted to the 11.1 V and 12.0 V points (docs/design.md, "Motor model"):
terminal resistance R = V / I_stall, output torque constant Kt = T_stall / I_stall
(gearbox losses included), back-EMF constant Ke from the no-load speeds given the
intrinsic friction. Rotor inertia, friction, stop stiffness and the thermal constants are
not published: they are plausible values, documented as such.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

RPM = 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class DataPoint:
    """One line of the e-manual's specification table."""

    volts: float
    stall_torque: float      # N m
    stall_current: float     # A
    no_load_rpm: float


@dataclass(frozen=True)
class MotorSpec:
    """A servo's motor and gearbox, referred to the output shaft (SI units)."""

    name: str
    gear_ratio: float
    published: tuple[DataPoint, ...]   # the data sheet, for checks and the benchmark
    resistance: float        # ohm, terminal
    kt: float                # N m / A at the output (gearbox efficiency included)
    ke: float                # V s / rad at the output
    rotor_inertia: float     # kg m^2 at the motor shaft (not published; plausible)
    friction: float          # N m Coulomb at the output, gearbox and bearings (plausible)
    stop_stiffness: float    # N m / rad of the gear train against a hard stop
    standby_current: float   # A (e-manual)
    heat_capacity: float     # J / K, lumped (plausible)
    thermal_resistance: float  # K / W to ambient (plausible)

    @property
    def inertia(self) -> float:
        """Rotor inertia seen at the output: J_rotor * N^2."""
        return self.rotor_inertia * self.gear_ratio ** 2

    @property
    def efficiency(self) -> float:
        """Gearbox efficiency implied by the fit (Kt / Ke)."""
        return self.kt / self.ke


def _stiffness(stall_torque: float) -> float:
    # The train yields about 4 encoder ticks (0.35 deg) at stall torque: the order of the
    # 0.25 deg backlash the e-manual gives for the XM430.
    return stall_torque / (4 * 2.0 * math.pi / 4096)


# XL430-W250: "1.4 N.m (at 11.1 V, 1.3 A), 1.5 N.m (at 12.0 V, 1.4 A)", "57 rev/min (at
# 11.1 V), 61 rev/min (at 12.0 V)", gear ratio 258.5 : 1, standby 52 mA, cored motor.
XL430_W250 = MotorSpec(
    "xl430-w250", 258.5,
    (DataPoint(11.1, 1.4, 1.3, 57.0), DataPoint(12.0, 1.5, 1.4, 61.0)),
    resistance=8.555, kt=1.074, ke=1.857, rotor_inertia=7.0e-8, friction=0.01,
    stop_stiffness=_stiffness(1.5), standby_current=0.052,
    heat_capacity=20.0, thermal_resistance=15.0)

# XM430-W350: "3.8 N.m (at 11.1 V, 2.1 A), 4.1 N.m (at 12.0 V, 2.3 A)", "43 rev/min (at
# 11.1 V), 46 rev/min (at 12.0 V)", gear ratio 353.5 : 1, standby 40 mA, coreless motor.
XM430_W350 = MotorSpec(
    "xm430-w350", 353.5,
    (DataPoint(11.1, 3.8, 2.1, 43.0), DataPoint(12.0, 4.1, 2.3, 46.0)),
    resistance=5.252, kt=1.796, ke=2.466, rotor_inertia=6.7e-8, friction=0.02,
    stop_stiffness=_stiffness(4.1), standby_current=0.040,
    heat_capacity=35.0, thermal_resistance=10.0)

# XM430-W210: "2.7 N.m (at 11.1 V, 2.1 A), 3.0 N.m (at 12.0 V, 2.3 A)", "70 rev/min (at
# 11.1 V), 77 rev/min (at 12.0 V)", gear ratio 212.6 : 1; the W350's motor.
XM430_W210 = MotorSpec(
    "xm430-w210", 212.6,
    (DataPoint(11.1, 2.7, 2.1, 70.0), DataPoint(12.0, 3.0, 2.3, 77.0)),
    resistance=5.252, kt=1.295, ke=1.492, rotor_inertia=6.7e-8, friction=0.015,
    stop_stiffness=_stiffness(3.0), standby_current=0.040,
    heat_capacity=35.0, thermal_resistance=10.0)

SPECS = {s.name: s for s in (XL430_W250, XM430_W350, XM430_W210)}


@dataclass(frozen=True)
class Load:
    """What the horn carries: inertia and friction added at the output."""

    name: str
    inertia: float           # kg m^2
    friction: float          # N m Coulomb
    viscous: float           # N m s / rad


# A bare horn: a few grams close to the axis. A head with a camera: about 0.35 kg of
# camera and bracket 6 cm from the axis (0.35 * 0.06^2 = 1.3e-3 kg m^2 plus the bracket),
# with the drag of its cable and bearing.
LOADS = {
    "horn": Load("horn", 2e-6, 0.0, 0.0),
    "camera": Load("camera", 1.5e-3, 0.03, 0.005),
}


@dataclass(frozen=True)
class Supply:
    """The supply the servo hangs on: its voltage and the resistance in series with it
    (supply, cable and connectors), through which the input voltage sags under current."""

    volts: float = 12.0
    resistance: float = 0.3   # ohm

    def __post_init__(self) -> None:
        if not (math.isfinite(self.volts) and self.volts > 0):
            raise ValueError(f"supply voltage must be > 0 V, got {self.volts}")
        if not (math.isfinite(self.resistance) and self.resistance >= 0):
            raise ValueError(f"source resistance must be >= 0 ohm, got {self.resistance}")


def spec_for(model: str) -> MotorSpec:
    """The motor constants of a servo model (``ValueError`` if there are none)."""
    try:
        return SPECS[model]
    except KeyError:
        raise ValueError(f"no motor model for {model!r}; dynamics='motor' supports "
                         f"{', '.join(SPECS)}") from None


def load_by_name(load: str | Load) -> Load:
    """A preset by name (``horn``, ``camera``) or a ``Load`` as given."""
    if isinstance(load, Load):
        return load
    try:
        return LOADS[load]
    except KeyError:
        raise ValueError(f"unknown load {load!r}; choose one of {', '.join(LOADS)} "
                         f"or pass a Load") from None
