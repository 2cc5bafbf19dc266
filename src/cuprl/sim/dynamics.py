"""Vehicle dynamics of the hybrid aerial-underwater vehicle (Hydrone), batched over N environments.

Two models (SPEC §3), both pure functions on a :class:`BodyState`:

- ``kinematic``: first-order tracking of the commanded world-frame velocity and yaw rate, identical in
  air and water. This is what the original Gazebo setup effectively gave the agent.
- ``hydrone``: forces. With submersion ``s`` in [0, 1] (smooth in the body height around z = 0):

      m_eff dv/dt = T + (s rho_w g V - m g) e_z - 1/2 rho_eff CdA |v_rel| v_rel      (per body axis)

  with ``rho_eff = rho_a + s (rho_w - rho_a)``, ``m_eff = m + s m_added`` and ``v_rel = v - u`` relative to
  the fluid (``u`` = wind in air, current in water, blended by ``s``). The thrust ``T`` comes from a PI
  velocity controller with gravity, nominal-buoyancy and drag feed-forward, saturated per medium: in air
  up to ``thrust_to_weight_air`` x weight and never downward (rotors are not reversible); in water up to
  ``thrust_max_water_n`` in any direction; in between a blend with a ventilation dip
  ``1 - k 4 s (1 - s)`` while the rotors cross the surface. The saturation gives vertical thrust
  priority, so the vehicle holds depth while the horizontal thrust left over sets its terminal speed.

The body only yaws (no roll/pitch state), so body axes are the world axes rotated by yaw about z. World
frame ENU, z up, water surface at z = 0; SI units; float32 tensors with a leading batch dimension N.
One :func:`step` advances a control period in ``round(ctrl_dt_s / sim_dt_s)`` substeps: of semi-implicit
Euler for ``hydrone``; for ``kinematic`` each substep is exact, and the period's substeps are evaluated
in closed form at once (:func:`_kinematic_period`, equal to the substep loop to rounding). Drag is
integrated linearly-implicitly (``|v_rel|`` from the old step), so its per-substep decay
``1 / (1 + dt c |v_rel| / m_eff)`` lies in (0, 1] at any speed: water drag (~800x air) cannot make the
integrator overshoot, even for a body entering the water fast.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from cuprl.config import check_choice, check_positive
from cuprl.errors import ConfigError, ShapeError

Vec3 = tuple[float, float, float]

DISTURBANCE_NOISE_DIM = 6
"""Standard-normal draws per env per control period: wind (3) then current (3)."""

MODELS = ("kinematic", "hydrone")


def _check_vec3(name: str, value: object, allow_zero: bool = True) -> tuple[float, float, float]:
    """Coerce a length-3 sequence (a TOML list or a tuple) to a tuple of finite numbers >= 0 (or > 0)."""
    ok = isinstance(value, (tuple, list)) and len(value) == 3
    if ok:
        for v in value:
            if (
                not isinstance(v, (int, float))
                or not math.isfinite(v)
                or v < 0
                or (v == 0 and not allow_zero)
            ):
                ok = False
    if not ok:
        bound = ">= 0" if allow_zero else "> 0"
        raise ConfigError(f"{name}={value!r} must be three finite numbers {bound} (x, y, z body axes)")
    return (float(value[0]), float(value[1]), float(value[2]))


@dataclass(frozen=True)
class CommandLimits:
    """Bounds of the commanded velocities an action in [-1, 1]^3 maps to (paper §4: 0 to 0.3 m/s)."""

    max_forward_mps: float = 0.3  # m/s, forward speed along the heading, command in [0, max] (paper)
    max_yaw_rate_rps: float = 0.3  # rad/s, yaw rate command in [-max, max] (paper)
    max_vertical_mps: float = 0.3  # m/s, vertical speed command in [-max, max] (paper)

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check_positive(f"CommandLimits.{f.name}", getattr(self, f.name))


@dataclass(frozen=True)
class KinematicParams:
    """The ``kinematic`` model: first-order velocity tracking, the same in air and water."""

    tau_s: float = 0.2  # s, time constant of velocity and yaw-rate tracking (ours, SPEC §3)

    def __post_init__(self) -> None:
        check_positive("KinematicParams.tau_s", self.tau_s)


@dataclass(frozen=True)
class HydroneParams:
    """The ``hydrone`` force model. Per-axis tuples are (x, y, z) in the body frame (yaw-rotated world).

    With the defaults: net buoyancy under water -0.785 N (sinks at ~0.09 m/s without thrust), terminal
    speed under the max forward command 0.3 m/s in air (the controller tracks it) and ~0.157 m/s under
    water (drag-limited), climb under water ~0.11 m/s, powered dive ~0.17 m/s.
    """

    mass_kg: float = 2.08  # kg, vehicle mass (ours, SPEC §3)
    volume_m3: float = (
        2.0e-3  # m^3, displaced volume; 2.0 L vs 2.08 kg gives slightly negative buoyancy (ours)
    )
    body_height_m: float = 0.1  # m, submersion goes 0 -> 1 over this height centred on z = 0 (ours, SPEC §3)
    rho_air_kgpm3: float = 1.225  # kg/m^3, air density, ISA sea level (ours)
    rho_water_kgpm3: float = 1000.0  # kg/m^3, fresh water: the arena is a pool (ours)
    gravity_mps2: float = 9.81  # m/s^2 (ours)
    drag_cda_m2: Vec3 = (0.15, 0.15, 0.20)  # m^2, drag coefficient x area per body axis, Cd~1 (ours)
    added_mass_kg: Vec3 = (1.0, 1.0, 2.0)  # kg, added mass per body axis when submerged (ours)
    vel_kp_per_s: float = 6.0  # 1/s, P gain on velocity error, as acceleration per m/s (ours)
    vel_ki_per_s2: float = 9.0  # 1/s^2, I gain; with kp a critically damped double pole at 3/s (ours)
    antiwindup_time_s: float = 0.67  # s, back-calculation tracking time, ~kp/ki (ours)
    drag_feedforward: bool = True  # feed forward the still-fluid drag at the commanded velocity (ours)
    thrust_to_weight_air: float = 2.0  # -, max total thrust in air / weight, typical multirotor (ours)
    thrust_max_water_n: float = 2.0  # N, max total thrust fully submerged, reversible (ours)
    ventilation_dip: float = 0.3  # -, k in the thrust factor 1 - k 4 s (1 - s) at the surface (ours)
    yaw_tau_air_s: float = 0.2  # s, yaw-rate time constant in air (ours)
    yaw_tau_water_s: float = 0.4  # s, yaw-rate time constant in water: added inertia and drag (ours)
    wind_sigma_mps: Vec3 = (0.3, 0.3, 0.05)  # m/s, stationary std of the wind per world axis (ours)
    wind_tau_s: float = 5.0  # s, wind correlation time (ours)
    current_sigma_mps: Vec3 = (0.05, 0.05, 0.01)  # m/s, stationary std of the water current (ours)
    current_tau_s: float = 10.0  # s, current correlation time (ours)

    def __post_init__(self) -> None:
        for name in (
            "mass_kg",
            "volume_m3",
            "body_height_m",
            "rho_air_kgpm3",
            "rho_water_kgpm3",
            "gravity_mps2",
            "vel_kp_per_s",
            "vel_ki_per_s2",
            "antiwindup_time_s",
            "thrust_to_weight_air",
            "thrust_max_water_n",
            "yaw_tau_air_s",
            "yaw_tau_water_s",
            "wind_tau_s",
            "current_tau_s",
        ):
            check_positive(f"HydroneParams.{name}", getattr(self, name))
        for name in ("drag_cda_m2", "added_mass_kg", "wind_sigma_mps", "current_sigma_mps"):
            # TOML gives lists; store tuples so the frozen dataclass stays hashable.
            object.__setattr__(self, name, _check_vec3(f"HydroneParams.{name}", getattr(self, name)))
        if not self.rho_water_kgpm3 > self.rho_air_kgpm3:
            raise ConfigError(
                f"HydroneParams.rho_water_kgpm3={self.rho_water_kgpm3!r} must exceed "
                f"rho_air_kgpm3={self.rho_air_kgpm3!r}"
            )
        if not self.thrust_to_weight_air > 1.0:
            raise ConfigError(
                f"HydroneParams.thrust_to_weight_air={self.thrust_to_weight_air!r} must be > 1 so the "
                "vehicle can hover in air"
            )
        if not self.thrust_max_water_n > -self.net_buoyancy_n:
            raise ConfigError(
                f"HydroneParams.thrust_max_water_n={self.thrust_max_water_n!r} must exceed the net weight "
                f"under water ({-self.net_buoyancy_n:.3f} N) so the vehicle can hold depth"
            )
        if not 0.0 <= self.ventilation_dip < 1.0:
            raise ConfigError(f"HydroneParams.ventilation_dip={self.ventilation_dip!r} must be in [0, 1)")

    @property
    def weight_n(self) -> float:
        """N, m g."""
        return self.mass_kg * self.gravity_mps2

    @property
    def buoyancy_full_n(self) -> float:
        """N, rho_w g V when fully submerged."""
        return self.rho_water_kgpm3 * self.gravity_mps2 * self.volume_m3

    @property
    def net_buoyancy_n(self) -> float:
        """N, buoyancy minus weight fully submerged; negative means the vehicle sinks (-0.785 N default)."""
        return self.buoyancy_full_n - self.weight_n

    @property
    def thrust_max_air_n(self) -> float:
        """N, max total thrust in air."""
        return self.thrust_to_weight_air * self.weight_n


@dataclass(frozen=True)
class DynamicsConfig:
    """Which dynamics model runs, at which physics step, with which parameters."""

    model: str = "hydrone"  # "kinematic" (paper preset, mirrors Gazebo) | "hydrone" (SPEC §3)
    sim_dt_s: float = 0.01  # s, physics substep (ref code: Gazebo step 0.01 s)
    kinematic: KinematicParams = field(default_factory=KinematicParams)
    hydrone: HydroneParams = field(default_factory=HydroneParams)
    disturbances: bool = True  # wind/current on; only the hydrone model uses them (ours)

    def __post_init__(self) -> None:
        check_choice("DynamicsConfig.model", self.model, MODELS)
        check_positive("DynamicsConfig.sim_dt_s", self.sim_dt_s)
        if not isinstance(self.kinematic, KinematicParams):
            raise ConfigError(f"DynamicsConfig.kinematic must be KinematicParams, got {self.kinematic!r}")
        if not isinstance(self.hydrone, HydroneParams):
            raise ConfigError(f"DynamicsConfig.hydrone must be HydroneParams, got {self.hydrone!r}")
        # The PI loop is integrated explicitly: keep its per-substep gain well inside the stable range.
        if self.model == "hydrone" and not self.hydrone.vel_kp_per_s * self.sim_dt_s < 0.5:
            raise ConfigError(
                f"DynamicsConfig.sim_dt_s={self.sim_dt_s!r} is too coarse for hydrone.vel_kp_per_s="
                f"{self.hydrone.vel_kp_per_s!r}: need kp * sim_dt_s < 0.5"
            )

    def substeps(self, ctrl_dt_s: float) -> int:
        """Physics substeps per control period; raises ConfigError unless a whole multiple of sim_dt_s."""
        check_positive("ctrl_dt_s", ctrl_dt_s)
        ratio = ctrl_dt_s / self.sim_dt_s
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6:
            raise ConfigError(
                f"ctrl_dt_s={ctrl_dt_s!r} must be a whole multiple of "
                f"DynamicsConfig.sim_dt_s={self.sim_dt_s!r}"
            )
        return n


@dataclass
class BodyState:
    """Per-env vehicle state. All float32 on one device.

    Attributes:
        pos: (N, 3) m, world position.
        yaw: (N,) rad, heading about +z from +x, wrapped to (-pi, pi].
        vel: (N, 3) m/s, world-frame linear velocity.
        yaw_rate: (N,) rad/s.
        ctrl_integral: (N, 3) m, integral of the world-frame velocity error (PI state, hydrone only).
        wind: (N, 3) m/s, air velocity (disturbance).
        current: (N, 3) m/s, water velocity (disturbance).
    """

    pos: Tensor
    yaw: Tensor
    vel: Tensor
    yaw_rate: Tensor
    ctrl_integral: Tensor
    wind: Tensor
    current: Tensor

    @staticmethod
    def at_rest(pos: Tensor, yaw: Tensor) -> BodyState:
        """A body at ``pos`` (N, 3) m, ``yaw`` (N,) rad; zero velocities, integrators and disturbances."""
        pos = pos.to(torch.float32)
        # Separate buffers: a caller editing one field in place must not change the others.
        return BodyState(
            pos=pos,
            yaw=wrap_angle(yaw.to(torch.float32)),
            vel=torch.zeros_like(pos),
            yaw_rate=torch.zeros_like(pos[:, 0]),
            ctrl_integral=torch.zeros_like(pos),
            wind=torch.zeros_like(pos),
            current=torch.zeros_like(pos),
        )

    def where(self, mask: Tensor, other: BodyState) -> BodyState:
        """Rows where ``mask`` (N,) bool is true take ``other``'s values; the rest keep ``self``'s."""
        out = {}
        for f in dataclasses.fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            m = mask.reshape(mask.shape + (1,) * (mine.dim() - 1))
            out[f.name] = torch.where(m, theirs, mine)
        return BodyState(**out)


def wrap_angle(angle: Tensor) -> Tensor:
    """Wrap ``angle`` (any shape, rad) to (-pi, pi]."""
    wrapped = angle - (2.0 * math.pi) * torch.ceil((angle - math.pi) / (2.0 * math.pi))
    # float32 rounding can land exactly on (or just below) -pi; pi is the representative we keep.
    return torch.where(wrapped <= -math.pi, wrapped + 2.0 * math.pi, wrapped)


def action_to_command(action: Tensor, limits: CommandLimits | None = None) -> Tensor:
    """Map actions to velocity commands (paper; order as ref code).

    Args:
        action: (N, 3) in [-1, 1], already validated finite and clipped by the caller.
        limits: command bounds; defaults to :class:`CommandLimits`.

    Returns:
        (N, 3) [forward speed in [0, max_forward] m/s, yaw rate in [-max, max] rad/s,
        vertical speed in [-max, max] m/s].
    """
    lim = limits if limits is not None else CommandLimits()
    forward = (action[:, 0] + 1.0) * (0.5 * lim.max_forward_mps)
    yaw_rate = action[:, 1] * lim.max_yaw_rate_rps
    vertical = action[:, 2] * lim.max_vertical_mps
    return torch.stack((forward, yaw_rate, vertical), dim=1)


def submersion(z: Tensor, body_height_m: float) -> Tensor:
    """Submerged fraction: smoothstep (C1) from 0 at z >= h/2 to 1 at z <= -h/2, 0.5 at z = 0.

    Args:
        z: (N,) m, body-centre height above the water surface.
        body_height_m: h, m.

    Returns:
        (N,) in [0, 1].
    """
    x = (0.5 - z / body_height_m).clamp(0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def thrust_limits(p: HydroneParams, s: Tensor) -> tuple[Tensor, Tensor]:
    """Available thrust at submersion ``s`` (N,).

    Returns:
        ``(t_max, t_z_min)``, each (N,) N: the bound on the total thrust magnitude (air and water maxima
        blended by ``s``, times the ventilation factor ``1 - k 4 s (1 - s)``), and the lowest vertical thrust,
        ``-s t_max``: 0 in air where rotors cannot reverse, full reverse when submerged.
    """
    blend = p.thrust_max_air_n + s * (p.thrust_max_water_n - p.thrust_max_air_n)
    t_max = blend * (1.0 - p.ventilation_dip * 4.0 * s * (1.0 - s))
    return t_max, -s * t_max


def surface_climb_margin_n(p: HydroneParams, samples: int = 1001) -> float:
    """N, min over submersion of (max vertical thrust - net weight).

    Positive means the vehicle can climb out of the water. A check on the parameters, not in the step path.
    """
    s = torch.linspace(0.0, 1.0, samples, dtype=torch.float64)
    t_max, _ = thrust_limits(p, s)
    return float((t_max - (p.weight_n - s * p.buoyancy_full_n)).min())


def _to_body(v: Tensor, c: Tensor, s: Tensor) -> Tensor:
    """World (N, 3) -> body frame for headings with cos ``c`` and sin ``s`` (N,)."""
    return torch.stack((c * v[:, 0] + s * v[:, 1], -s * v[:, 0] + c * v[:, 1], v[:, 2]), dim=1)


def _to_world(v: Tensor, c: Tensor, s: Tensor) -> Tensor:
    """Body (N, 3) -> world frame for headings with cos ``c`` and sin ``s`` (N,)."""
    return torch.stack((c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]), dim=1)


def _vec(values: Vec3, like: Tensor) -> Tensor:
    return torch.tensor(values, dtype=like.dtype, device=like.device)


def passive_force(p: HydroneParams, body: BodyState, disturbances: bool = True) -> Tensor:
    """Gravity + buoyancy + drag on ``body`` without thrust, (N, 3) N in the world frame.

    For checks and diagnostics; :func:`step` integrates the same terms (drag implicitly).
    """
    s = submersion(body.pos[:, 2], p.body_height_m)
    c, sn = torch.cos(body.yaw), torch.sin(body.yaw)
    rho = p.rho_air_kgpm3 + s * (p.rho_water_kgpm3 - p.rho_air_kgpm3)
    fluid = (
        body.wind + s[:, None] * (body.current - body.wind) if disturbances else torch.zeros_like(body.vel)
    )
    v_rel = _to_body(body.vel - fluid, c, sn)
    drag = -0.5 * rho[:, None] * _vec(p.drag_cda_m2, body.vel) * v_rel.abs() * v_rel
    force = _to_world(drag, c, sn)
    vertical = s * p.buoyancy_full_n - p.weight_n
    return force + torch.stack((torch.zeros_like(s), torch.zeros_like(s), vertical), dim=1)


def _ou_advance(x: Tensor, sigma: Vec3, tau_s: float, dt_s: float, noise: Tensor) -> Tensor:
    """Exact Ornstein-Uhlenbeck update over ``dt_s``: keeps the stationary std ``sigma`` (3,) at any dt."""
    a = math.exp(-dt_s / tau_s)
    return a * x + math.sqrt(1.0 - a * a) * _vec(sigma, x) * noise


def stationary_disturbances(p: HydroneParams, noise: Tensor) -> tuple[Tensor, Tensor]:
    """Wind and current drawn from their stationary distributions, e.g. for an episode start.

    Args:
        noise: (N, 6) standard normal.

    Returns:
        ``(wind, current)``, each (N, 3) m/s.
    """
    return _vec(p.wind_sigma_mps, noise) * noise[:, :3], _vec(p.current_sigma_mps, noise) * noise[:, 3:]


def _kinematic_substep(p: KinematicParams, b: BodyState, command: Tensor, dt: float) -> BodyState:
    """One substep of the ``kinematic`` model, the reference :func:`_kinematic_period` is exact for
    (tests compare the two): dv/dt = (v_cmd - v) / tau and d(yaw rate)/dt likewise, discretised exactly
    over ``dt`` with the command held, then the position and yaw advanced by the new rates."""
    keep = math.exp(-dt / p.tau_s)
    c, s = torch.cos(b.yaw), torch.sin(b.yaw)
    v_cmd = torch.stack((command[:, 0] * c, command[:, 0] * s, command[:, 2]), dim=1)
    vel = v_cmd + (b.vel - v_cmd) * keep
    yaw_rate = command[:, 1] + (b.yaw_rate - command[:, 1]) * keep
    return dataclasses.replace(
        b, pos=b.pos + dt * vel, yaw=wrap_angle(b.yaw + dt * yaw_rate), vel=vel, yaw_rate=yaw_rate
    )


@functools.lru_cache(maxsize=16)
def _kinematic_weights(
    tau_s: float, dt: float, n: int, device: torch.device, dtype: torch.dtype
) -> tuple[Tensor, Tensor, Tensor, float, float]:
    """The closed form's constants for n substeps of ``dt`` (:func:`_kinematic_period`)."""
    k = math.exp(-dt / tau_s)
    geo = [sum(k**i for i in range(1, m + 1)) for m in range(n + 1)]  # G_m = k + ... + k^m
    as_t = functools.partial(torch.tensor, device=device, dtype=dtype)
    before = as_t(list(range(n)))  # substep j (1..n) steers by the yaw after j - 1 substeps
    geo_before = as_t(geo[:n])
    vel_w = as_t([(1.0 - k) * k ** (n - j) for j in range(1, n + 1)])
    pos_w = as_t([1.0 - k ** (n - j + 1) for j in range(1, n + 1)])
    return before, geo_before, torch.stack((vel_w, pos_w), 1), k**n, geo[n]


def _kinematic_period(p: KinematicParams, b: BodyState, command: Tensor, dt: float, n: int) -> BodyState:
    """``n`` substeps of :func:`_kinematic_substep` in closed form (one batch of tensor ops, not n).

    With k = exp(-dt / tau) and the command (u, r_cmd, w) held: the yaw rate after j substeps is
    r_j = r_cmd + (r_0 - r_cmd) k^j, so the yaw is psi_j = psi_0 + dt (j r_cmd + (r_0 - r_cmd) G_j),
    G_j = k + ... + k^j. Substep j tracks v_cmd,j = (u cos psi_{j-1}, u sin psi_{j-1}, w), and
    v_j = k v_{j-1} + (1 - k) v_cmd,j unrolls to v_n = k^n v_0 + sum_j (1 - k) k^(n-j) v_cmd,j and
    p_n = p_0 + dt (G_n v_0 + sum_j (1 - k^(n-j+1)) v_cmd,j).
    """
    before, geo_before, weights, k_n, geo_n = _kinematic_weights(p.tau_s, dt, n, b.yaw.device, b.yaw.dtype)
    u, r_cmd, w = command.unbind(1)
    r_off = b.yaw_rate - r_cmd
    psi = b.yaw[:, None] + dt * (before * r_cmd[:, None] + geo_before * r_off[:, None])  # (N, n)
    sums = torch.stack((torch.cos(psi), torch.sin(psi)), 1) @ weights  # (N, 2 [x, y], 2 [vel, pos])
    sums = sums * u[:, None, None]
    vel_w_sum, pos_w_sum = 1.0 - k_n, n - geo_n  # the sums of the weights (the vertical command's)
    vz = w * vel_w_sum
    vel = k_n * b.vel + torch.stack((sums[:, 0, 0], sums[:, 1, 0], vz), 1)
    pos = b.pos + dt * (geo_n * b.vel + torch.stack((sums[:, 0, 1], sums[:, 1, 1], w * pos_w_sum), 1))
    yaw = wrap_angle(b.yaw + dt * (n * r_cmd + geo_n * r_off))
    return dataclasses.replace(b, pos=pos, yaw=yaw, vel=vel, yaw_rate=r_cmd + r_off * k_n)


def _hydrone_substep(
    p: HydroneParams,
    b: BodyState,
    command: Tensor,
    dt: float,
    disturbances: bool,
    cda: Tensor,
    added: Tensor,
) -> BodyState:
    s = submersion(b.pos[:, 2], p.body_height_m)
    s3 = s[:, None]
    c, sn = torch.cos(b.yaw), torch.sin(b.yaw)
    rho = p.rho_air_kgpm3 + s * (p.rho_water_kgpm3 - p.rho_air_kgpm3)
    drag_c = 0.5 * rho[:, None] * cda  # (N, 3) N/(m/s)^2 per body axis
    m_eff = p.mass_kg + s3 * added  # (N, 3) kg per body axis
    net_vertical = s * p.buoyancy_full_n - p.weight_n  # (N,) N, gravity + buoyancy

    # PI velocity controller in acceleration units, mapped to force through the model's own m_eff.
    zero = torch.zeros_like(s)
    v_cmd = torch.stack((command[:, 0] * c, command[:, 0] * sn, command[:, 2]), dim=1)
    err = v_cmd - b.vel
    acc_des = _to_body(p.vel_kp_per_s * err + p.vel_ki_per_s2 * b.ctrl_integral, c, sn)
    f_des = m_eff * acc_des - torch.stack((zero, zero, net_vertical), dim=1)
    if p.drag_feedforward:
        # The controller does not know the wind or current; the integrator takes them up.
        v_cmd_b = torch.stack((command[:, 0], zero, command[:, 2]), dim=1)
        f_des = f_des + drag_c * v_cmd_b.abs() * v_cmd_b

    # Saturation with vertical priority (as multirotor allocators do): depth holding wins over speed.
    t_max, t_z_min = thrust_limits(p, s)
    t_z = torch.minimum(torch.maximum(f_des[:, 2], t_z_min), t_max)
    h_avail = torch.sqrt((t_max * t_max - t_z * t_z).clamp_min(0.0))
    h_des = torch.linalg.vector_norm(f_des[:, :2], dim=1)
    h_scale = torch.minimum(torch.ones_like(h_des), h_avail / h_des.clamp_min(1e-12))
    thrust = torch.cat((f_des[:, :2] * h_scale[:, None], t_z[:, None]), dim=1)

    # Back-calculation anti-windup: while saturated, the integrator tracks what the thrust can deliver.
    excess = _to_world((thrust - f_des) / (m_eff * (p.vel_ki_per_s2 * p.antiwindup_time_s)), c, sn)
    integral = b.ctrl_integral + dt * (err + excess)

    # Velocity update in the body frame, drag linearly implicit (see module docstring).
    if disturbances:
        fluid = _to_body(b.wind + s3 * (b.current - b.wind), c, sn)
    else:
        fluid = torch.zeros_like(b.vel)
    v_b = _to_body(b.vel, c, sn)
    k = drag_c * (v_b - fluid).abs()  # (N, 3) N/(m/s), drag = -k (v - u)
    force = thrust + torch.stack((zero, zero, net_vertical), dim=1) + k * fluid
    v_b = (v_b + dt * force / m_eff) / (1.0 + dt * k / m_eff)
    vel = _to_world(v_b, c, sn)

    tau_yaw = p.yaw_tau_air_s + s * (p.yaw_tau_water_s - p.yaw_tau_air_s)
    yaw_rate = command[:, 1] + (b.yaw_rate - command[:, 1]) * torch.exp(-dt / tau_yaw)
    return dataclasses.replace(
        b,
        pos=b.pos + dt * vel,
        yaw=wrap_angle(b.yaw + dt * yaw_rate),
        vel=vel,
        yaw_rate=yaw_rate,
        ctrl_integral=integral,
    )


def step(
    cfg: DynamicsConfig, body: BodyState, command: Tensor, ctrl_dt_s: float, noise: Tensor | None = None
) -> BodyState:
    """Advance one control period.

    Args:
        cfg: dynamics configuration.
        body: state, N envs.
        command: (N, 3) [forward m/s along heading (cos yaw, sin yaw, 0), yaw rate rad/s, vertical m/s],
            as from :func:`action_to_command`; held for the whole period.
        ctrl_dt_s: s, control period; a whole multiple of ``cfg.sim_dt_s`` (else ConfigError).
        noise: (N, 6) standard normal, advancing the wind (3) and current (3) OU processes once per
            period; ignored (and may be None) for the kinematic model or with disturbances off, in
            which case wind and current pass through unchanged and do not act.

    Returns:
        The state after ``ctrl_dt_s``. Nothing is mutated.
    """
    n_sub = cfg.substeps(ctrl_dt_s)
    n = body.pos.shape[0]
    if command.shape != (n, 3):
        raise ShapeError(f"command must have shape ({n}, 3), got {tuple(command.shape)}")
    dt = cfg.sim_dt_s
    if cfg.model == "kinematic":
        return _kinematic_period(cfg.kinematic, body, command, dt, n_sub)

    p = cfg.hydrone
    if cfg.disturbances:
        if noise is None or noise.shape != (n, DISTURBANCE_NOISE_DIM):
            raise ShapeError(
                f"noise must have shape ({n}, {DISTURBANCE_NOISE_DIM}), got "
                f"{None if noise is None else tuple(noise.shape)}"
            )
        body = dataclasses.replace(
            body,
            wind=_ou_advance(body.wind, p.wind_sigma_mps, p.wind_tau_s, ctrl_dt_s, noise[:, :3]),
            current=_ou_advance(body.current, p.current_sigma_mps, p.current_tau_s, ctrl_dt_s, noise[:, 3:]),
        )
    cda, added = _vec(p.drag_cda_m2, body.vel), _vec(p.added_mass_kg, body.vel)
    for _ in range(n_sub):
        body = _hydrone_substep(p, body, command, dt, cfg.disturbances, cda, added)
    return body
