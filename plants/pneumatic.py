"""Pneumatic servo cylinder lifting a load (SPEC §1; Richer & Hurmuzlu 2000 model).

The mechanics (piston + rod + load on a vertical slide joint, gravity, viscous friction
``beta x'`` as joint damping, end stops as joint limits) are MuJoCo's, from
``mjcf/pneumatic.xml``. The two chamber pressures are plant states integrated here at
every physics substep (``dt / substeps``, 1 ms by default), together with the physics (one
compiled loop per sample, :func:`_chamber_substeps`):

* valve mass flows from the valve command and the current pressures
  (:func:`valve_mass_flow`),
* chamber energy equations (``a_in = 1.4``, ``a_out = 1``, ``a = 1.2``)::

      p1' = [R T (a_in m1_in - a_out m1_out) - a p1 A1 x'] / V1,  V1 = V01 + A1 (S/2 + x)
      p2' = [R T (a_in m2_in - a_out m2_out) + a p2 A2 x'] / V2,  V2 = V02 + A2 (S/2 - x)

* the piston force ``p1 A1 - p2 A2 - p_a A_r`` (plus the load-force disturbance) written to
  ``qfrc_applied`` before each ``mj_step``. MuJoCo adds gravity ``-m g`` and the damping
  ``-beta x'``, so the piston obeys
  ``(m_p + m_L) x'' = p1 A1 - p2 A2 - p_a A_r - m g - beta x' + w``.

Chamber 1 (cap side, full bore ``A1``) is below the piston, chamber 2 (rod side,
``A2 = A1 - A_r``) above it; ``x`` is measured from mid-stroke, positive up.

Valves: four valves act as one SISO input ``u`` in [-5, 5] V. For ``u >= 0`` valves S1 (supply
-> chamber 1) and S4 (chamber 2 -> exhaust) open with area ``|u| * valve_area_per_volt``; for
``u < 0`` S2 (chamber 1 -> exhaust) and S3 (supply -> chamber 2). ``u = 0`` closes all four,
so the chambers are sealed air springs that hold the load.

Numerics (documented choices):

* The unchoked flow law has an infinite slope ``d m / d p_d`` as ``p_d / p_u -> 1`` (a
  ``sqrt(1 - r^((k-1)/k))`` singularity), which makes an explicit update stiff and
  chattering near equilibrium. Above the pressure ratio ``linear_ratio`` (0.995 by
  default) the flow is replaced by the straight line from its value at ``linear_ratio`` to
  zero at ratio 1: continuous, monotone, zero at equal pressures, with a finite slope
  (chamber time constant >= about 2.5 ms at the smallest chamber volume with full valve
  opening, so the 1 ms explicit update is stable and non-oscillatory).
  ``linear_ratio = 1`` gives the exact law.
* Each substep the pressure change due to valve flow is limited so that it never carries a
  chamber past the pressure of the reservoir it is connected to (supply or ambient); the
  flow cannot push pressure past its source, whatever the step size. The piston's
  compression term is not limited (a sealed chamber compressed by the load may exceed the
  supply pressure, as a real one would). Pressures are floored at ``PRESSURE_FLOOR`` (1 kPa)
  and volumes at ``VOLUME_FLOOR`` purely as NaN guards; in normal operation neither is met.

Default parameters (SI), chosen after a throw-away prototype (SPEC §1) so that closed-loop
responses take a few seconds at the 0.1 s sample: bore 32 mm, rod 12 mm, stroke 0.5 m,
piston + rod 0.5 kg, load 10 kg, dead volumes 2e-5 m^3 each, beta 100 N s/m, effective
valve area 2e-7 m^2 per volt (1e-6 m^2 at 5 V), discharge coefficient 1 (the area is an
effective area), supply 6 bar abs, ambient 1 bar abs, T = 293 K, R = 287 J/(kg K). With
these the sealed-chamber (air-spring) resonance at mid-stroke is about 2.5 Hz with damping
ratio about 0.3, and the full-opening slew rate is about 0.3-0.4 m/s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import mujoco
import numba
import numpy as np

from plantlab.plants import native
from plantlab.plants.base import Plant, Signal
from plantlab.plants.errors import PlantError
from plantlab.plants.references import steps
from plantlab.plants.rollout import Scenario

#: ratio of specific heats of air
K_AIR = 1.4
#: choked-flow constant ``sqrt(k/R (2/(k+1))^((k+1)/(k-1)))`` (SI)
C1 = 0.040418
#: unchoked-flow constant ``sqrt(2k / (R (k-1)))`` (SI)
C2 = 0.156174
#: the flow is choked for ``p_down / p_up <= CRITICAL_RATIO``
CRITICAL_RATIO = 0.528
#: default pressure ratio above which the flow law is linearised to zero at ratio 1
LINEAR_RATIO = 0.995
#: NaN guards (never reached in normal operation)
PRESSURE_FLOOR = 1.0e3
VOLUME_FLOOR = 1.0e-9

_INV_K = 1.0 / K_AIR
_EXP_K = (K_AIR - 1.0) / K_AIR


@numba.njit(cache=True)
def _unchoked_shape(r: float) -> float:
    """``r^(1/k) sqrt(1 - r^((k-1)/k))``, the unchoked flow per ``C2 Cf A p_u / sqrt(T)``."""
    return r**_INV_K * math.sqrt(max(1.0 - r**_EXP_K, 0.0))


@numba.njit(cache=True)
def valve_mass_flow(
    p_up: float,
    p_down: float,
    area: float,
    discharge_coefficient: float = 1.0,
    temperature: float = 293.0,
    linear_ratio: float = LINEAR_RATIO,
) -> float:
    """Mass flow (kg/s) through a valve orifice from ``p_up`` to ``p_down``.

    Richer & Hurmuzlu's law: choked if ``p_down / p_up <= 0.528``,
    ``m = Cf A C1 p_u / sqrt(T)``; otherwise
    ``m = Cf A C2 (p_u / sqrt(T)) r^(1/k) sqrt(1 - r^((k-1)/k))``, ``r = p_d / p_u``.
    Above ``r = linear_ratio`` the law is replaced by the straight line from its value at
    ``linear_ratio`` to 0 at ``r = 1`` (removes the infinite slope at ``r -> 1``; pass
    ``linear_ratio=1.0`` for the exact law).

    Parameters
    ----------
    p_up, p_down : float
        Pressures (Pa, absolute) on the nominal upstream and downstream sides.
    area : float
        Orifice area (m^2); ``<= 0`` means closed.
    discharge_coefficient : float, optional
        ``Cf``.
    temperature : float, optional
        Upstream gas temperature (K).
    linear_ratio : float, optional
        Pressure ratio in ``(CRITICAL_RATIO, 1]`` above which the flow is linearised.

    Returns
    -------
    float
        Mass flow from ``p_up`` to ``p_down``; negative (reverse flow, with the roles of the
        two sides swapped) when ``p_down > p_up``; 0 for equal pressures or a closed valve.
    """
    if area <= 0.0:
        return 0.0
    if p_down > p_up:
        p_up, p_down, sign = p_down, p_up, -1.0
    else:
        sign = 1.0
    if p_up <= 0.0:
        return 0.0
    scale = discharge_coefficient * area * p_up / math.sqrt(temperature)
    r = p_down / p_up
    if r <= CRITICAL_RATIO:
        return sign * scale * C1
    if r > linear_ratio:
        return sign * scale * C2 * _unchoked_shape(linear_ratio) * (1.0 - r) / (1.0 - linear_ratio)
    return sign * scale * C2 * _unchoked_shape(r)


@numba.njit(cache=True)
def _valve_pressure_step(
    mass_flow: float, gain_in: float, gain_out: float, volume: float, source: float, p: float
) -> float:
    """Chamber pressure change over one substep from a valve's mass flow (kg/s).

    ``gain_in = R T a_in h`` for inflow, ``gain_out = R T a_out h`` for outflow; the change
    never carries the chamber past the ``source`` pressure its valve connects it to.
    """
    if mass_flow > 0.0:
        dp = gain_in * mass_flow / volume
        return dp if dp < source - p else source - p
    if mass_flow < 0.0:
        dp = gain_out * mass_flow / volume
        return dp if dp > source - p else source - p
    return 0.0


def _chamber_substeps(step: Any, model: Any, data: Any, qpos: np.ndarray, qvel: np.ndarray,
                      qfrc: np.ndarray, constants: tuple[float, ...], p1: float, p2: float,
                      substeps: int) -> tuple[float, float]:
    """``substeps`` times: piston force to ``qfrc[0]``, chamber update, ``step(model, data)``.

    Written once for both callers: :class:`PneumaticServo` runs it compiled
    (``_compiled_chamber_substeps``) with the C ``mj_step`` on addresses
    (:mod:`plantlab.plants.native`), or as Python with ``mujoco.mj_step``. ``constants`` are
    ``(valve area, source 1, source 2, Cf, T, linear ratio, A1, A2, R T a_in h,
    R T a_out h, a A1 h, a A2 h, S/2, V01, V02, p_a A_r - w)``. Returns ``(p1, p2)``; the
    force of the final pressures is left in ``qfrc[0]``.
    """
    (area, src1, src2, cf, temp, rlin, a1, a2, rth_in, rth_out, ah1, ah2, half, v01, v02,
     f_rod) = constants
    for _ in range(substeps):
        x = qpos[0]
        v = qvel[0]
        qfrc[0] = p1 * a1 - p2 * a2 - f_rod
        vol1 = max(v01 + a1 * (half + x), VOLUME_FLOOR)
        vol2 = max(v02 + a2 * (half - x), VOLUME_FLOOR)
        dp1 = -p1 * ah1 * v / vol1
        dp2 = p2 * ah2 * v / vol2
        if area > 0.0:
            dp1 += _valve_pressure_step(valve_mass_flow(src1, p1, area, cf, temp, rlin),
                                        rth_in, rth_out, vol1, src1, p1)
            dp2 += _valve_pressure_step(valve_mass_flow(src2, p2, area, cf, temp, rlin),
                                        rth_in, rth_out, vol2, src2, p2)
        p1 = max(p1 + dp1, PRESSURE_FLOOR)
        p2 = max(p2 + dp2, PRESSURE_FLOOR)
        step(model, data)
    qfrc[0] = p1 * a1 - p2 * a2 - f_rod
    return p1, p2


_compiled_chamber_substeps = numba.njit(cache=True)(_chamber_substeps)


@dataclasses.dataclass(frozen=True)
class PneumaticParams:
    """Physical parameters (SI, pressures absolute). See the module docstring for the choices.

    Attributes
    ----------
    load_mass, piston_mass : float
        Load (kg) and piston + rod (kg).
    friction : float
        Viscous friction ``beta`` (N s/m), MJCF joint damping.
    supply_pressure, ambient_pressure : float
        Supply and exhaust (ambient) pressures (Pa).
    temperature, gas_constant : float
        Air temperature (K) and gas constant (J/(kg K)).
    bore, rod_diameter, stroke : float
        Cylinder bore, rod diameter and stroke (m); end stops at ``+/- stroke / 2``.
    dead_volume_1, dead_volume_2 : float
        Chamber volumes at the end of the stroke (m^3), cap side and rod side.
    valve_area_per_volt : float
        Valve orifice area per volt of ``|u|`` (m^2/V).
    discharge_coefficient : float
        ``Cf`` of the valve flow law.
    heat_ratio_in, heat_ratio_out, heat_ratio_piston : float
        Polytropic coefficients of inflow, outflow and piston work (``a_in``, ``a_out``,
        ``a``).
    linear_ratio : float
        Pressure ratio above which the valve flow law is linearised (see
        :func:`valve_mass_flow`).
    gravity : float
        Gravitational acceleration (m/s^2), acting along -x.
    """

    load_mass: float = 10.0
    piston_mass: float = 0.5
    friction: float = 100.0
    supply_pressure: float = 6.0e5
    ambient_pressure: float = 1.0e5
    temperature: float = 293.0
    gas_constant: float = 287.0
    bore: float = 0.032
    rod_diameter: float = 0.012
    stroke: float = 0.5
    dead_volume_1: float = 2.0e-5
    dead_volume_2: float = 2.0e-5
    valve_area_per_volt: float = 2.0e-7
    discharge_coefficient: float = 1.0
    heat_ratio_in: float = 1.4
    heat_ratio_out: float = 1.0
    heat_ratio_piston: float = 1.2
    linear_ratio: float = LINEAR_RATIO
    gravity: float = 9.81


class PneumaticServo(Plant):
    """Pneumatic servo: state ``[x, x', p1, p2]``, input the valve command (V).

    ``x`` is the piston position from mid-stroke (m, up positive), ``p1``/``p2`` the
    cap-side (below) and rod-side (above) chamber pressures (Pa, absolute). The output is
    the position. The disturbance is an external vertical force on the load (N, up
    positive). :meth:`default_state` is at rest at mid-stroke with sealed chambers whose
    pressures hold the load.
    """

    name = "pneumatic"
    xml_file = "pneumatic.xml"
    Params = PneumaticParams
    state_signal = Signal(("position", "velocity", "p1", "p2"), ("m", "m/s", "Pa", "Pa"))
    input_signal = Signal(("valve",), ("V",))
    output_signal = Signal(("position",), ("m",))
    disturbance_signal = Signal(("load_force",), ("N",))
    disturbance_joints = ("stroke",)
    default_dt = 0.1
    default_substeps = 100
    python_dynamics = True
    baseline = "pid"
    #: valve volts per metre of position error, derivative on the measured position; no
    #: integral action (the plant integrates)
    controller_defaults = {"pid": {"kp": 40.0, "ki": 0.0, "kd": 2.0, "error_index": (0,)}}

    def default_scenario(self) -> Scenario:
        """Set-point steps of +/-5 and +/-15 cm about mid-stroke, 4 s apart."""
        return Scenario(reference=steps([0, 4, 8, 12, 16],
                                        [[0.0], [0.05], [-0.05], [0.15], [-0.15]]))
    #: valve command limits (V)
    valve_limit = 5.0

    # ----------------------------------------------------------------- construction
    @classmethod
    def _validate_params(cls, params: PneumaticParams) -> None:
        super()._validate_params(params)
        p = params
        positive = (
            "supply_pressure", "ambient_pressure", "temperature", "gas_constant", "bore",
            "rod_diameter", "stroke", "dead_volume_1", "dead_volume_2", "valve_area_per_volt",
            "discharge_coefficient", "heat_ratio_in", "heat_ratio_out", "heat_ratio_piston",
        )
        for key in positive:
            if getattr(p, key) <= 0:
                raise PlantError(f"{cls.name}: {key} must be > 0")
        if p.friction < 0 or p.gravity < 0:
            raise PlantError(f"{cls.name}: friction and gravity must be >= 0")
        if p.supply_pressure <= p.ambient_pressure:
            raise PlantError(f"{cls.name}: supply_pressure must exceed ambient_pressure")
        if p.rod_diameter >= p.bore:
            raise PlantError(f"{cls.name}: rod_diameter must be smaller than bore")
        if not CRITICAL_RATIO < p.linear_ratio <= 1.0:
            raise PlantError(f"{cls.name}: linear_ratio must lie in ({CRITICAL_RATIO}, 1]")

    def _edit_spec(self, spec: mujoco.MjSpec) -> None:
        p = self.params
        spec.option.gravity = [0.0, 0.0, -p.gravity]
        half = 0.5 * p.stroke
        joint = spec.joint("stroke")
        joint.range = [-half, half]
        joint.damping = [p.friction, 0.0, 0.0]
        # masses (inertias scaled with them; irrelevant to the slide joint but kept consistent)
        piston, load = spec.body("piston"), spec.body("load")
        piston.inertia = np.asarray(piston.inertia) * (p.piston_mass / piston.mass)
        piston.mass = p.piston_mass
        load.inertia = np.asarray(load.inertia) * (p.load_mass / load.mass)
        load.mass = p.load_mass
        # visuals follow bore, rod and stroke (piston 20 mm thick, caps 15 mm)
        r_bore, r_rod = 0.5 * p.bore, 0.5 * p.rod_diameter
        barrel_half = half + 0.01
        cap_z = barrel_half + 0.0075
        spec.geom("barrel").size = [r_bore + 0.004, barrel_half, 0.0]
        spec.geom("piston").size = [r_bore - 0.0002, 0.01, 0.0]
        spec.geom("rod").size = [r_rod, 0.0, 0.0]
        rod_top = p.stroke + 0.12
        spec.geom("rod").fromto = [0, 0, 0.01, 0, 0, rod_top]
        load.pos = [0, 0, rod_top + 0.05]
        for geom, z in (("cap_bottom", -cap_z), ("cap_top", cap_z)):
            spec.geom(geom).pos = [0, 0, z]
            spec.geom(geom).size = [r_bore + 0.01, 0.0075, 0.0]
        for geom, z in (("port_1", -cap_z), ("port_2", cap_z)):
            spec.geom(geom).fromto = [r_bore + 0.01, 0, z, r_bore + 0.044, 0, z]
        spec.geom("mount").pos = [0, 0, -cap_z - 0.02]
        spec.geom("floor").pos = [0, 0, -cap_z - 0.0325]

    def _setup(self) -> None:
        p = self.params
        # derived constants of the chamber model (plain floats for the inner loop)
        self.area_1 = math.pi * p.bore**2 / 4.0
        self.area_rod = math.pi * p.rod_diameter**2 / 4.0
        self.area_2 = self.area_1 - self.area_rod
        self._u = 0.0
        self._w = np.zeros(1)
        self._p1 = self._p2 = p.ambient_pressure

    # ------------------------------------------------------------------ interface
    def _input_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Valve command limits ``(-5 V, +5 V)`` (no MJCF actuator carries them)."""
        return np.array([-self.valve_limit]), np.array([self.valve_limit])

    def actuator_names(self) -> tuple[str, ...]:
        """None: the valve command drives the chamber model, not an MJCF actuator."""
        return ()

    def _apply_input(self, u: np.ndarray) -> None:
        self._u = float(u[0])

    def reset(self, x0: Sequence[float] | None = None) -> np.ndarray:
        """Reset as :meth:`Plant.reset`; the valves start closed until the next step."""
        self._u = 0.0
        return super().reset(x0)

    @property
    def total_mass(self) -> float:
        """Moving mass ``m_p + m_L`` (kg), as compiled by MuJoCo."""
        return float(self.model.body_subtreemass[self.model.body("piston").id])

    def default_state(self) -> np.ndarray:
        """At rest at mid-stroke, sealed chambers holding the load.

        The pressures are placed symmetrically about the mid-supply pressure,
        ``p1 + p2 = p_s + p_a``, and solve ``p1 A1 - p2 A2 - p_a A_r = m g`` exactly (with
        the mass and gravity MuJoCo uses), so with closed valves nothing moves.

        Raises
        ------
        PlantError
            If the supply cannot hold the load that way (``p1 > p_s``).
        """
        p = self.params
        weight = self.total_mass * -float(self.model.opt.gravity[2])
        mid = 0.5 * (p.supply_pressure + p.ambient_pressure)
        d = (weight + p.ambient_pressure * self.area_rod - mid * self.area_rod) / (
            self.area_1 + self.area_2
        )
        p1 = mid + d
        p2 = (p1 * self.area_1 - p.ambient_pressure * self.area_rod - weight) / self.area_2
        if not (p.ambient_pressure <= p2 and p1 <= p.supply_pressure):
            raise PlantError(
                f"{self.name}: a load of {weight:.1f} N cannot be held at rest with supply "
                f"{p.supply_pressure:.0f} Pa (needs p1 = {p1:.0f} Pa, p2 = {p2:.0f} Pa)"
            )
        return np.array([0.0, 0.0, p1, p2])

    def state(self) -> np.ndarray:
        return np.array([self.data.qpos[0], self.data.qvel[0], self._p1, self._p2])

    def _write_state(self, x: np.ndarray) -> None:
        if x[2] <= 0 or x[3] <= 0:
            raise PlantError(f"{self.name}: chamber pressures must be > 0 Pa, got {x[2:]}")
        self.data.qpos[0] = x[0]
        self.data.qvel[0] = x[1]
        self._p1, self._p2 = float(x[2]), float(x[3])
        self.data.qfrc_applied[0] = self.piston_force()

    def output(self) -> np.ndarray:
        return np.array([self.data.qpos[0]])

    def reference_qpos(self, r: Sequence[float]) -> np.ndarray:
        """The piston and load at the set-point (the reference is the position)."""
        qpos = self.data.qpos.copy()
        qpos[0] = float(np.asarray(r, float).reshape(-1)[0])
        return qpos

    # ------------------------------------------------------------ named accessors
    def position(self) -> float:
        """Piston position from mid-stroke (m, up positive)."""
        return float(self.data.qpos[0])

    def velocity(self) -> float:
        """Piston velocity (m/s)."""
        return float(self.data.qvel[0])

    def pressures(self) -> np.ndarray:
        """Chamber pressures ``[p1, p2]`` (Pa, absolute)."""
        return np.array([self._p1, self._p2])

    def piston_force(self) -> float:
        """Pneumatic force on the piston ``p1 A1 - p2 A2 - p_a A_r`` (N, up positive)."""
        return (
            self._p1 * self.area_1
            - self._p2 * self.area_2
            - self.params.ambient_pressure * self.area_rod
        )

    def valve_flows(self, u: float | None = None) -> tuple[float, float]:
        """Mass flows into chambers 1 and 2 (kg/s) at the current pressures.

        ``u`` defaults to the valve command held now.
        """
        u = self._u if u is None else float(u)
        p = self.params
        area = abs(u) * p.valve_area_per_volt
        src1, src2 = (
            (p.supply_pressure, p.ambient_pressure) if u >= 0
            else (p.ambient_pressure, p.supply_pressure)
        )
        args = (area, p.discharge_coefficient, p.temperature, p.linear_ratio)
        return valve_mass_flow(src1, self._p1, *args), valve_mass_flow(src2, self._p2, *args)

    # ------------------------------------------------------------------ dynamics
    def dynamics(self, x: np.ndarray, u: float, w: float = 0.0) -> np.ndarray:
        """The continuous-time model ``x' = f(x, u, w)``, ``[x', x'', p1', p2']``.

        The equations the plant integrates, for paper-mode studies and checks. Not
        modelled here: the end stops (MuJoCo joint limits) and the per-substep limiter
        that keeps valve flow from carrying a chamber past its source pressure.

        Parameters
        ----------
        x : array_like, shape (4,)
            State ``[position, velocity, p1, p2]``.
        u : float
            Valve command (V), not saturated here.
        w : float, optional
            Load-force disturbance (N, up positive).
        """
        p = self.params
        pos, vel, p1, p2 = (float(v) for v in x)
        area = abs(float(u)) * p.valve_area_per_volt
        src1, src2 = (
            (p.supply_pressure, p.ambient_pressure) if u >= 0
            else (p.ambient_pressure, p.supply_pressure)
        )
        args = (area, p.discharge_coefficient, p.temperature, p.linear_ratio)
        m1 = valve_mass_flow(src1, p1, *args)
        m2 = valve_mass_flow(src2, p2, *args)
        rt = p.gas_constant * p.temperature
        v1 = p.dead_volume_1 + self.area_1 * (0.5 * p.stroke + pos)
        v2 = p.dead_volume_2 + self.area_2 * (0.5 * p.stroke - pos)
        a_in, a_out, a = p.heat_ratio_in, p.heat_ratio_out, p.heat_ratio_piston
        dp1 = (rt * (a_in if m1 > 0 else a_out) * m1 - a * p1 * self.area_1 * vel) / v1
        dp2 = (rt * (a_in if m2 > 0 else a_out) * m2 + a * p2 * self.area_2 * vel) / v2
        force = p1 * self.area_1 - p2 * self.area_2 - p.ambient_pressure * self.area_rod
        acc = (force + w - p.friction * vel) / self.total_mass - p.gravity
        return np.array([vel, acc, dp1, dp2])

    def _advance(self) -> None:
        """``substeps`` substeps: chamber update (explicit, 1st order) + ``mj_step`` each,
        compiled (:func:`_chamber_substeps` with MuJoCo's C ``mj_step``) where the library
        loads, else the same function in Python."""
        p = self.params
        model, data = self.model, self.data
        h = float(model.opt.timestep)
        u = self._u
        if u >= 0.0:
            src1, src2 = p.supply_pressure, p.ambient_pressure
        else:
            src1, src2 = p.ambient_pressure, p.supply_pressure
        rth = p.gas_constant * p.temperature * h
        a1, a2 = self.area_1, self.area_2
        constants = (
            abs(u) * p.valve_area_per_volt, src1, src2, p.discharge_coefficient,
            p.temperature, p.linear_ratio, a1, a2, rth * p.heat_ratio_in,
            rth * p.heat_ratio_out, p.heat_ratio_piston * a1 * h, p.heat_ratio_piston * a2 * h,
            0.5 * p.stroke, p.dead_volume_1, p.dead_volume_2,
            p.ambient_pressure * self.area_rod - float(self._w[0]),
        )
        args = (data.qpos, data.qvel, data.qfrc_applied, constants, self._p1, self._p2,
                self.substeps)
        if native.MJ_STEP is None:
            p1, p2 = _chamber_substeps(mujoco.mj_step, model, data, *args)
        else:
            p1, p2 = _compiled_chamber_substeps(native.MJ_STEP, model._address,
                                                data._address, *args)
        self._p1, self._p2 = float(p1), float(p2)
