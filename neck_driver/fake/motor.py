"""The motor dynamics model (``dynamics=motor``): the firmware's loop driving a DC motor.

Per the e-manual's position-controller diagram: the profile generator (``motion``) makes the
desired trajectory; feedforward and PID turn it into PWM (K_PP = P/128, K_PI = I/65536,
K_PD = D/16, K_FF1 = FF1/4, K_FF2 = FF2/4), limited by Goal PWM and PWM Limit; the PWM
drives a DC motor and gearbox (``plant``) against the load, its friction and the hard
stops (springs). Integrated on a fixed 1 ms grid of the servo clock (semi-implicit Euler,
damping implicit), advanced lazily to the time of a read, so a simulated clock gives the
same answer however it is read. The control period is that step; the PID sees the encoder
in whole ticks and differentiates per step (desired velocity and acceleration per ms and
ms^2). Where the e-manual is silent (rates, windows, the overload rule) the choices are in
docs/design.md, "Motor model". Steps where nothing can change (the horn stuck by friction,
the profile over) are jumped in one go, the temperature in closed form.
"""

from __future__ import annotations

import math

from neck_driver.control_table import HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_OVERLOAD, Reg
from neck_driver.fake.memory import ControlMemory
from neck_driver.fake.model import Reading
from neck_driver.fake.motion import VELOCITY_UNIT, Joint, Profile
from neck_driver.fake.plant import Load, MotorSpec, Supply

DT = 1e-3                 # s, integration step and control period
PWM_FULL = 885            # PWM units at 100 % duty (0.113 % per unit, e-manual)
CURRENT_UNIT = 2.69e-3    # A per Present Current unit (XM430, e-manual)
IN_POSITION_TICKS = 10    # |goal - present| window of In-Position (our choice)
FOLLOWING_TICKS = 20      # lag behind the trajectory, at full output, of Following Error
OVERLOAD_RATIO = 0.9      # |current| / stall current counted as maximum output
_STICK = 1.0              # tick/s below which static friction can hold the horn
_TICK = 2.0 * math.pi / 4096.0
_T2A = 1.0 / _TICK


class MotorDynamics:
    """One servo's loop, motor, load and temperature (servo frame, ticks and seconds)."""

    def __init__(self, spec: MotorSpec, position: float, lo: float, hi: float, *, load: Load,
                 supply: Supply, overload_time: float, temperature: float, current_sensing: bool):
        self.spec, self.load = spec, load
        self._vs, self._rs = supply.volts, supply.resistance
        self._iq = spec.standby_current
        self._inertia = spec.inertia + load.inertia
        self._friction = spec.friction + load.friction
        self._stop_damping = 2.0 * math.sqrt(spec.stop_stiffness * self._inertia)   # zeta 1
        self._over_steps = max(1, round(overload_time / DT))
        self._current_sensing = current_sensing
        self._lo, self._hi = lo, hi
        self._x = min(max(float(position), lo), hi)
        self._v = 0.0
        self._ref = Joint(self._x)          # the profile generator: no stops
        self._torque = False
        self._k = 0                       # the state is at time k * DT
        self._integral = self._e_prev = self._u = self._i = 0.0
        self._vin = self._vs - self._rs * self._iq
        self._ambient = self._temp = float(temperature)
        self._external = 0.0
        self._over = 0                    # consecutive steps at maximum output
        self._contact: float | None = None
        # Register-derived settings; ``configure`` sets them from the memory.
        self._kpp = self._kpi = self._kpd = self._kff1 = self._kff2 = 0.0
        self._cap, self._threshold, self._armed = float(PWM_FULL), 10, 0
        self._temp_limit, self._vmin, self._vmax = math.inf, 0.0, math.inf

    # ------------------------------------------------------------------ registers
    @property
    def torque(self) -> bool:
        return self._torque

    @property
    def arrival(self) -> float:
        return self._ref.traj.end

    def configure(self, memory: ControlMemory) -> None:
        g = memory.get
        self._kpp, self._kpi = g(Reg.POSITION_P_GAIN) / 128.0, g(Reg.POSITION_I_GAIN) / 65536.0
        self._kpd = g(Reg.POSITION_D_GAIN) / 16.0
        self._kff1 = g(Reg.FEEDFORWARD_1ST_GAIN) / 4.0
        self._kff2 = g(Reg.FEEDFORWARD_2ND_GAIN) / 4.0
        self._cap = float(min(g(Reg.PWM_LIMIT), abs(g(Reg.GOAL_PWM))))
        self._threshold = g(Reg.MOVING_THRESHOLD)
        self._temp_limit = float(g(Reg.TEMPERATURE_LIMIT))
        # In volts, widened by half a unit: the limits compare the rounded register value.
        self._vmin = (g(Reg.MIN_VOLTAGE_LIMIT) - 0.5) / 10
        self._vmax = (g(Reg.MAX_VOLTAGE_LIMIT) + 0.5) / 10
        self._armed = g(Reg.SHUTDOWN)

    # ------------------------------------------------------------------ commands
    def release(self, t: float) -> None:
        self._torque = False
        self._ref.rest_at(t, self._x)

    def hold(self, t: float) -> None:
        self._torque = True
        self._integral = self._e_prev = 0.0
        self._ref.rest_at(t, float(math.floor(self._x + 0.5)))

    def move_to(self, t: float, target: float, profile: Profile) -> None:
        # "The profile creates desired velocity trajectory based on present velocity", over
        # the distance from the present position (e-manual, Profile Velocity).
        self._ref.move_to(t, target, profile, start=(self._x, self._v))

    def nudge(self, delta: float) -> None:
        self._x = min(max(self._x + delta, self._lo), self._hi)
        self._v = 0.0
        self._ref.rest_at(self._k * DT, self._x)

    def place(self, t: float, x: float, lo: float, hi: float) -> None:
        self._lo, self._hi = lo, hi
        self._x, self._v = min(max(x, lo), hi), 0.0
        self._ref.rest_at(t, self._x)

    def set_temperature(self, celsius: float) -> None:
        self._temp = float(celsius)

    def set_supply(self, volts: float) -> None:
        self._vs = Supply(volts, self._rs).volts

    def set_external_torque(self, newton_metres: float) -> None:
        if not math.isfinite(newton_metres):
            raise ValueError(f"external torque must be finite, got {newton_metres}")
        self._external = float(newton_metres)

    # ------------------------------------------------------------------ queries
    def state(self, t: float) -> tuple[float, float]:
        return self._x, self._v

    def rest_position(self) -> float:
        return self._x

    def profile_ongoing(self, t: float) -> bool:
        return self._torque and t < self._ref.traj.end

    def pushing_since(self) -> float | None:
        return self._contact

    @property
    def current(self) -> float:
        """Motor current now, A (signed; positive drives the positive direction)."""
        return self._i

    @property
    def input_voltage(self) -> float:
        return self._vin

    @property
    def temperature(self) -> float:
        return self._temp

    def report(self, t: float) -> Reading:
        x, v, u = self._x, self._v, self._u
        q = math.floor(x + 0.5)
        torque = self._torque
        traj = self._ref.traj
        tx, tv = traj.at(t) if torque else (x, 0.0)
        ongoing = torque and t < traj.end
        stall = self._vin / self.spec.resistance
        load = max(-1000, min(1000, round(1000.0 * self._i / stall))) if stall > 0 else 0
        vel = abs(round(v / VELOCITY_UNIT))
        in_position = (torque and not ongoing and abs(traj.target - q) <= IN_POSITION_TICKS
                       and vel <= self._threshold)
        following = torque and abs(u) >= self._cap and abs(tx - q) > FOLLOWING_TICKS
        current = round(self._i / CURRENT_UNIT) if self._current_sensing else 0
        return Reading(x, v, tx, tv, round(u), load, current, ongoing, in_position, following,
                       traj.kind if torque else 0, round(self._vin * 10), round(self._temp))

    # ------------------------------------------------------------------ integration
    def advance(self, t: float) -> tuple[float, int] | None:
        """Integrate up to the last grid time <= ``t``; the first alarm (time, flags) if one
        is raised on the way (the state is then at that time)."""
        k_end = int(math.floor(t / DT + 1e-6))
        if k_end <= self._k:
            return None
        return self._run(k_end)

    def _run(self, k_end: int) -> tuple[float, int] | None:
        s = self.spec
        r, kt, ke, vs, rs, iq = s.resistance, s.kt, s.ke, self._vs, self._rs, self._iq
        vq = vs - rs * iq
        a_drive = DT * _T2A / self._inertia      # tick/s per N m
        b_gain = DT / self._inertia               # per (N m s / rad)
        fric, visc, ext = self._friction, self.load.viscous, self._external
        ks, cs, lo, hi = s.stop_stiffness * _TICK, self._stop_damping, self._lo, self._hi
        heat_c, cool = DT / s.heat_capacity, DT / (s.heat_capacity * s.thermal_resistance)
        kpp, kpi, kpd = self._kpp, self._kpi, self._kpd
        kff1, kff2, cap = self._kff1 * 1e-3, self._kff2 * 1e-6, self._cap
        armed, over_steps, tlim = self._armed, self._over_steps, self._temp_limit
        vmin, vmax = self._vmin, self._vmax
        torque = self._torque
        traj = self._ref.traj
        segs = [(g.t0, g.t1, g.x0, g.v0, g.a) for g in traj.segments]
        end, target = traj.end, traj.target
        x, v, integ, e_prev, temp, amb = self._x, self._v, self._integral, self._e_prev, \
            self._temp, self._ambient
        u = i = 0.0
        vin = vq
        over, contact = self._over, self._contact
        k, si, nseg = self._k, 0, len(segs)
        alarm: tuple[float, int] | None = None
        floor = math.floor
        while k < k_end:
            tk = k * DT
            if torque:
                if tk >= end or not nseg:
                    xd, vd, ad = target, 0.0, 0.0
                else:
                    while si < nseg - 1 and tk >= segs[si][1]:
                        si += 1
                    t0, _, x0, v0, a0 = segs[si]
                    tau = tk - t0 if tk > t0 else 0.0
                    xd, vd, ad = x0 + tau * (v0 + 0.5 * a0 * tau), v0 + a0 * tau, a0
                e = xd - floor(x + 0.5)     # the encoder: whole ticks
                de = e - e_prev
                e_prev = e
                u = kpp * e + kpi * integ + kpd * de + kff1 * vd + kff2 * ad
                # Conditional integration (anti-windup): not further into saturation.
                winds = kpi != 0.0 and e != 0.0
                if u > cap:
                    u = cap
                    winds = winds and e < 0.0
                elif u < -cap:
                    u = -cap
                    winds = winds and e > 0.0
                if winds:
                    integ += e
                d = u / PWM_FULL
                den = r + d * d * rs
                i = (d * vq - ke * v * _TICK) / den
                vin = vs - rs * (iq + d * i)
                drive = kt * d * vq / den + ext
                damp = kt * ke / den + visc
            else:
                u = i = de = 0.0
                winds = False
                vin = vq
                drive, damp = ext, visc
            if x > hi:
                drive -= ks * (x - hi)
                damp += cs
                in_contact = True
            elif x < lo:
                drive += ks * (lo - x)
                damp += cs
                in_contact = True
            else:
                in_contact = False
            if -fric <= drive <= fric and -_STICK < v < _STICK:
                v_new = 0.0   # static friction holds: stuck (an exact equilibrium)
            else:
                sgn = 1.0 if v > 0.0 or (v == 0.0 and drive > 0.0) else -1.0
                v_new = (v + a_drive * (drive - sgn * fric)) / (1.0 + b_gain * damp)
                if v_new * sgn <= 0.0:
                    v_new = 0.0
            x += v_new * DT
            temp += heat_c * i * i * r - cool * (temp - amb)
            k += 1
            if in_contact and torque:
                if contact is None:
                    contact = k * DT
            else:
                contact = None
            at_max = torque and abs(i) * r >= OVERLOAD_RATIO * vin
            over = over + 1 if at_max else 0
            if armed & HW_OVERLOAD and over >= over_steps:
                alarm = (k * DT, HW_OVERLOAD)
            elif armed & HW_OVERHEATING and temp > tlim:
                alarm = (k * DT, HW_OVERHEATING)
            elif armed & HW_INPUT_VOLTAGE and not vmin <= vin <= vmax:
                alarm = (k * DT, HW_INPUT_VOLTAGE)
            if alarm is not None:
                v = v_new
                break
            # Stuck (no motion before or after the step) with nothing left to change it:
            # every later step repeats this one but for the temperature and the counter.
            if v_new == 0.0 and v == 0.0 and k < k_end and not winds \
                    and (not torque or (tk >= end and de == 0.0)):
                n, flags = k_end - k, 0
                steady = amb + i * i * r * s.thermal_resistance
                m = _first_above(temp, steady, 1.0 - cool, tlim)
                if armed & HW_OVERHEATING and m is not None and m <= n:
                    n, flags = m, HW_OVERHEATING
                if at_max and armed & HW_OVERLOAD and over_steps - over <= n:
                    n, flags = over_steps - over, HW_OVERLOAD
                temp = _relax(temp, steady, 1.0 - cool, n)
                k += n
                over = over + n if at_max else 0
                if flags:
                    alarm = (k * DT, flags)
                    break
            v = v_new
        self._x, self._v, self._integral, self._e_prev = x, v, integ, e_prev
        self._u, self._i, self._vin, self._temp = u, i, vin, temp
        self._over, self._contact, self._k = over, contact, k
        return alarm


def _relax(temp: float, steady: float, ratio: float, n: int) -> float:
    """The temperature after ``n`` steps of the first-order recurrence (exact)."""
    return steady + (temp - steady) * ratio ** n


def _first_above(temp: float, steady: float, ratio: float, limit: float) -> int | None:
    """The first step count after which the temperature exceeds ``limit``, if it ever does."""
    if temp > limit or steady <= limit:
        return None
    n = max(1, math.ceil(math.log((limit - steady) / (temp - steady)) / math.log(ratio)))
    while n > 1 and _relax(temp, steady, ratio, n - 1) > limit:
        n -= 1
    while _relax(temp, steady, ratio, n) <= limit:
        n += 1
    return n
