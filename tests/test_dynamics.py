"""Vehicle dynamics: closed forms for the kinematic model and the OU disturbances, physical expectations
(hover, terminal speeds, buoyancy, continuity through the surface) for the hydrone model."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.errors import ConfigError
from cuprl.sim.dynamics import (
    DISTURBANCE_NOISE_DIM,
    BodyState,
    CommandLimits,
    DynamicsConfig,
    HydroneParams,
    KinematicParams,
    action_to_command,
    passive_force,
    stationary_disturbances,
    step,
    submersion,
    surface_climb_margin_n,
    thrust_limits,
    wrap_angle,
)

CTRL_DT = 0.2
HYDRONE = DynamicsConfig()
CALM = DynamicsConfig(disturbances=False)


def rest(z: list[float], yaw: list[float] | None = None) -> BodyState:
    pos = torch.zeros(len(z), 3)
    pos[:, 2] = torch.tensor(z)
    return BodyState.at_rest(pos, torch.tensor(yaw if yaw is not None else [0.0] * len(z)))


def zero_noise(n: int) -> torch.Tensor:
    return torch.zeros(n, DISTURBANCE_NOISE_DIM)


def run(cfg: DynamicsConfig, body: BodyState, command: torch.Tensor, seconds: float) -> BodyState:
    for _ in range(round(seconds / CTRL_DT)):
        body = step(cfg, body, command, CTRL_DT, zero_noise(body.pos.shape[0]))
    return body


def trace(cfg: DynamicsConfig, body: BodyState, command: torch.Tensor, substeps: int) -> list[BodyState]:
    """Every substep's state (one substep per call)."""
    out = [body]
    for _ in range(substeps):
        out.append(step(cfg, out[-1], command, cfg.sim_dt_s, zero_noise(body.pos.shape[0])))
    return out


# --- kinematic --------------------------------------------------------------------------------------------


def test_kinematic_matches_closed_form_exponential_response():
    tau, dt, yaw0 = 0.2, 0.01, 0.7
    cfg = DynamicsConfig(model="kinematic", kinematic=KinematicParams(tau_s=tau))
    body = rest([1.0], [yaw0])
    command = torch.tensor([[0.3, 0.0, -0.2]])
    v_cmd = torch.tensor([0.3 * math.cos(yaw0), 0.3 * math.sin(yaw0), -0.2])
    n = 0
    for t_end in (0.2, 0.4, 1.0):
        body = run(cfg, body, command, t_end - n * dt)
        n = round(t_end / dt)
        keep = math.exp(-n * dt / tau)
        torch.testing.assert_close(body.vel[0], v_cmd * (1 - keep), atol=1e-6, rtol=1e-5)
        # Semi-implicit Euler: pos_n = dt sum_{k=1..n} v_k, v_k = v_cmd (1 - a^k), a = exp(-dt / tau).
        a = math.exp(-dt / tau)
        travelled = v_cmd * dt * (n - a * (1 - a**n) / (1 - a))
        torch.testing.assert_close(
            body.pos[0] - torch.tensor([0.0, 0.0, 1.0]), travelled, atol=1e-5, rtol=1e-4
        )


def test_kinematic_converges_to_commanded_velocity_and_yaw_rate_in_both_media():
    cfg = DynamicsConfig(model="kinematic")
    body = rest([2.0, -0.5], [0.0, 1.0])
    command = torch.tensor([[0.3, 0.2, 0.1], [0.3, -0.2, -0.1]])
    # Under a yaw rate the heading turns, so check the speed along the (current) heading.
    body = run(cfg, body, command, 3.0)
    heading = torch.stack((torch.cos(body.yaw), torch.sin(body.yaw)), dim=1)
    forward = (body.vel[:, :2] * heading).sum(1)
    torch.testing.assert_close(forward, torch.tensor([0.3, 0.3]), atol=0.01, rtol=0)
    torch.testing.assert_close(body.vel[:, 2], torch.tensor([0.1, -0.1]), atol=1e-4, rtol=0)
    torch.testing.assert_close(body.yaw_rate, torch.tensor([0.2, -0.2]), atol=1e-4, rtol=0)


# --- commands and angles ----------------------------------------------------------------------------------


def test_action_to_command_maps_extremes_to_documented_limits():
    action = torch.tensor([[-1.0, -1.0, -1.0], [0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    expected = torch.tensor([[0.0, -0.3, -0.3], [0.15, 0.0, 0.0], [0.3, 0.3, 0.3]])
    torch.testing.assert_close(action_to_command(action), expected)
    limits = CommandLimits(max_forward_mps=1.0, max_yaw_rate_rps=0.5, max_vertical_mps=2.0)
    torch.testing.assert_close(
        action_to_command(action, limits), torch.tensor([[0.0, -0.5, -2.0], [0.5, 0.0, 0.0], [1.0, 0.5, 2.0]])
    )


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-1.0, 1.0, width=32)] * 3), min_size=1, max_size=16))
def test_action_to_command_is_the_affine_map_into_the_limits(rows):
    action = torch.tensor(rows, dtype=torch.float32)
    cmd = action_to_command(action)
    torch.testing.assert_close(cmd[:, 0], (action[:, 0] + 1) / 2 * 0.3)
    torch.testing.assert_close(cmd[:, 1], action[:, 1] * 0.3)
    torch.testing.assert_close(cmd[:, 2], action[:, 2] * 0.3)
    assert (cmd[:, 0] >= 0).all() and (cmd[:, 0] <= 0.3 + 1e-7).all()
    assert (cmd[:, 1:].abs() <= 0.3 + 1e-7).all()


@settings(max_examples=100, deadline=None)
@given(st.floats(-100.0, 100.0, width=32))
def test_wrap_angle_lands_in_half_open_interval_and_keeps_direction(angle):
    a = torch.tensor([angle, math.pi, -math.pi], dtype=torch.float32)
    w = wrap_angle(a)
    assert (w > -math.pi).all() and (w <= math.pi).all()
    torch.testing.assert_close(torch.cos(w), torch.cos(a), atol=1e-4, rtol=0)
    torch.testing.assert_close(torch.sin(w), torch.sin(a), atol=1e-4, rtol=0)


@pytest.mark.parametrize("model", ["kinematic", "hydrone"])
def test_yaw_stays_wrapped_while_spinning(model):
    cfg = DynamicsConfig(model=model)
    body = rest([2.0, -0.5], [3.1, -3.1])
    command = torch.tensor([[0.1, 0.3, 0.0], [0.1, -0.3, 0.0]])
    crossed = torch.zeros(2, dtype=torch.bool)
    for _ in range(20):
        before = body.yaw
        body = step(cfg, body, command, CTRL_DT, zero_noise(2))
        assert (body.yaw > -math.pi).all() and (body.yaw <= math.pi).all()
        crossed |= (body.yaw - before).abs() > math.pi
    assert crossed.all()  # both bodies went through +-pi, so the wrap was exercised


# --- hydrone: hover, terminal speed, buoyancy ------------------------------------------------------------


def test_hydrone_holds_hover_in_air_and_water_with_zero_command():
    body0 = rest([2.0, -0.5])
    body = run(HYDRONE, body0, torch.zeros(2, 3), 10.0)
    assert (body.pos - body0.pos).abs().max() < 1e-4
    assert body.vel.abs().max() < 1e-5


def test_hydrone_terminal_forward_speed_is_far_lower_in_water_than_in_air():
    p = HYDRONE.hydrone
    body = run(HYDRONE, rest([2.0, -0.5]), torch.tensor([[0.3, 0.0, 0.0]] * 2), 10.0)
    air, water = body.vel[:, 0].tolist()
    assert air == pytest.approx(0.3, abs=2e-3)
    assert 0.1 < water < 0.6 * air
    # Oracle: under water the thrust left after holding depth balances the drag at terminal speed.
    horizontal = math.sqrt(p.thrust_max_water_n**2 - p.net_buoyancy_n**2)
    assert water == pytest.approx(
        math.sqrt(horizontal / (0.5 * p.rho_water_kgpm3 * p.drag_cda_m2[0])), rel=1e-3
    )
    assert body.pos[:, 2].tolist() == pytest.approx([2.0, -0.5], abs=1e-4)  # depth held meanwhile


def test_forward_command_points_along_heading():
    body = run(CALM, rest([2.0], [math.pi / 2]), torch.tensor([[0.3, 0.0, 0.0]]), 5.0)
    torch.testing.assert_close(body.vel[0], torch.tensor([0.0, 0.3, 0.0]), atol=2e-3, rtol=0)


def test_passive_vertical_force_sinks_slowly_in_water_and_falls_in_air():
    p = HYDRONE.hydrone
    f = passive_force(p, rest([1.0, -0.5]))
    air, water = f[:, 2].tolist()
    assert air == pytest.approx(-p.mass_kg * p.gravity_mps2, rel=1e-6)
    assert water == pytest.approx(p.rho_water_kgpm3 * p.gravity_mps2 * p.volume_m3 - p.weight_n, rel=1e-5)
    assert -1.0 < water < 0.0  # slightly negative: sinks slowly
    assert abs(water) < 0.05 * abs(air)
    # Drag opposes motion relative to the fluid, ~800x stronger in water.
    moving = dataclasses.replace(rest([1.0, -0.5]), vel=torch.tensor([[0.3, 0.0, 0.0]] * 2))
    fx = passive_force(p, moving)[:, 0]
    assert (fx < 0).all() and fx[1] / fx[0] == pytest.approx(p.rho_water_kgpm3 / p.rho_air_kgpm3, rel=1e-4)


def test_submersion_is_one_below_zero_above_half_at_surface_monotone_and_smooth():
    h = 0.1
    assert submersion(torch.tensor([-h / 2, -0.3, -5.0]), h).tolist() == [1.0, 1.0, 1.0]
    assert submersion(torch.tensor([h / 2, 0.3, 5.0]), h).tolist() == [0.0, 0.0, 0.0]
    assert submersion(torch.tensor([0.0]), h).item() == pytest.approx(0.5)
    z = torch.linspace(0.2, -0.2, 4001)
    s = submersion(z, h)
    ds = s[1:] - s[:-1]
    assert (ds >= 0).all()
    # Continuous with a bounded slope (smoothstep: max 1.5 / h) and a continuous slope (C1).
    step_z = 0.4 / 4000
    assert ds.max() <= 1.5 / h * step_z * (1 + 1e-3)
    assert (ds[1:] - ds[:-1]).abs().max() < 1e-5


def test_thrust_limits_in_air_cannot_push_down_and_dip_at_surface():
    p = HYDRONE.hydrone
    t_max, t_z_min = thrust_limits(p, torch.tensor([0.0, 0.5, 1.0]))
    assert t_max.tolist() == pytest.approx(
        [
            2 * p.weight_n,
            (1 - p.ventilation_dip) * (2 * p.weight_n + p.thrust_max_water_n) / 2,
            p.thrust_max_water_n,
        ],
        rel=1e-5,
    )
    assert t_z_min[0].item() == 0.0 and t_z_min[2].item() == pytest.approx(-p.thrust_max_water_n)
    assert surface_climb_margin_n(p) > 0


# --- hydrone: crossing the surface ------------------------------------------------------------------------


def test_crossing_the_surface_is_continuous_and_both_ways_possible():
    # Row 0 climbs from z = -0.5 into the air, row 1 dives from z = +0.5 into the water.
    states = trace(CALM, rest([-0.5, 0.5]), torch.tensor([[0.0, 0.0, 0.3], [0.0, 0.0, -0.3]]), 1200)
    z = torch.stack([b.pos[:, 2] for b in states])
    v = torch.stack([b.vel for b in states])
    dt = CALM.sim_dt_s
    assert z[-1, 0] > 0.5 and z[-1, 1] < -0.5
    assert (z[0, 0] < 0 < z[-1, 0]) and (z[0, 1] > 0 > z[-1, 1])
    # No jumps: position moves at most |v| dt, velocity at most a bounded acceleration (< 3 m/s^2) * dt.
    assert (z[1:] - z[:-1]).abs().max() < 0.35 * dt
    assert (v[1:] - v[:-1]).abs().max() < 3.0 * dt
    assert v[:, :, :2].abs().max() == 0.0  # nothing horizontal leaks in


def test_fast_water_entry_stays_stable():
    # Dropped into the water at 5 m/s: implicit drag must brake it, not flip the sign or blow up.
    body = dataclasses.replace(rest([0.2]), vel=torch.tensor([[0.0, 0.0, -5.0]]))
    states = trace(CALM, body, torch.zeros(1, 3), 100)
    vz = torch.stack([b.vel[0, 2] for b in states])
    assert torch.isfinite(vz).all()
    assert vz.abs().max() <= 5.0 + 0.1 and vz[-1].abs() < 0.2


# --- disturbances -----------------------------------------------------------------------------------------


def test_disturbances_off_equals_on_with_zero_noise():
    body = rest([2.0, -0.5], [0.3, -1.0])
    command = torch.tensor([[0.3, 0.1, 0.1], [0.2, -0.2, -0.1]])
    off, on = body, body
    for _ in range(10):
        off = step(CALM, off, command, CTRL_DT, torch.randn(2, DISTURBANCE_NOISE_DIM))
        on = step(HYDRONE, on, command, CTRL_DT, zero_noise(2))
    for f in dataclasses.fields(BodyState):
        assert torch.equal(getattr(off, f.name), getattr(on, f.name)), f.name


def test_same_noise_gives_identical_results_and_noise_moves_the_body():
    command = torch.tensor([[0.3, 0.1, 0.0], [0.3, 0.1, 0.0]])
    noise = torch.randn(10, 2, DISTURBANCE_NOISE_DIM, generator=torch.Generator().manual_seed(3))
    results = []
    for _ in range(2):
        body = rest([2.0, -0.5])
        for k in range(10):
            body = step(HYDRONE, body, command, CTRL_DT, noise[k])
        results.append(body)
    for f in dataclasses.fields(BodyState):
        assert torch.equal(getattr(results[0], f.name), getattr(results[1], f.name)), f.name
    calm = run(CALM, rest([2.0, -0.5]), command, 2.0)
    assert not torch.equal(calm.pos, results[0].pos)
    assert results[0].wind.abs().sum() > 0 and results[0].current.abs().sum() > 0


def test_ou_disturbance_decays_exponentially_and_keeps_stationary_std():
    p = HYDRONE.hydrone
    body = dataclasses.replace(
        rest([2.0]), wind=torch.tensor([[1.0, -0.5, 0.2]]), current=torch.tensor([[0.1, 0.0, -0.1]])
    )
    body = step(HYDRONE, body, torch.zeros(1, 3), CTRL_DT, zero_noise(1))
    torch.testing.assert_close(
        body.wind[0], torch.tensor([1.0, -0.5, 0.2]) * math.exp(-CTRL_DT / p.wind_tau_s)
    )
    torch.testing.assert_close(
        body.current[0], torch.tensor([0.1, 0.0, -0.1]) * math.exp(-CTRL_DT / p.current_tau_s)
    )
    # From the stationary law, one step keeps the per-axis std (oracle: sigma).
    n = 20000
    gen = torch.Generator().manual_seed(0)
    wind, current = stationary_disturbances(p, torch.randn(n, 6, generator=gen))
    body = dataclasses.replace(rest([2.0] * n), wind=wind, current=current)
    body = step(HYDRONE, body, torch.zeros(n, 3), CTRL_DT, torch.randn(n, 6, generator=gen))
    torch.testing.assert_close(body.wind.std(0), torch.tensor(p.wind_sigma_mps), rtol=0.03, atol=0)
    torch.testing.assert_close(body.current.std(0), torch.tensor(p.current_sigma_mps), rtol=0.03, atol=0)


# --- state and config -------------------------------------------------------------------------------------


@settings(max_examples=30, deadline=None)
@given(st.lists(st.booleans(), min_size=1, max_size=12))
def test_body_state_where_picks_rows(mask_list):
    n = len(mask_list)
    mask = torch.tensor(mask_list)

    def filled(value: float) -> BodyState:
        return BodyState(
            *[torch.full((n, 3), value) if d else torch.full((n,), value) for d in (1, 0, 1, 0, 1, 1, 1)]
        )

    a, b = filled(1.0), filled(2.0)
    out = a.where(mask, b)
    for f in dataclasses.fields(BodyState):
        t = getattr(out, f.name)
        expected = torch.where(mask, 2.0, 1.0)
        assert torch.equal(t if t.dim() == 1 else t[:, 0], expected), f.name
        assert t.shape == getattr(a, f.name).shape


def test_at_rest_has_zero_velocities_and_independent_buffers():
    body = rest([1.0, -1.0], [4.0, 0.0])
    assert body.yaw[0].item() == pytest.approx(4.0 - 2 * math.pi)
    for name in ("vel", "yaw_rate", "ctrl_integral", "wind", "current"):
        assert getattr(body, name).abs().sum() == 0
    body.vel += 1.0
    assert body.wind.abs().sum() == 0 and body.ctrl_integral.abs().sum() == 0


@pytest.mark.parametrize("ctrl_dt", [0.015, 0.005, 0.0, -0.2])
def test_ctrl_dt_not_a_whole_multiple_of_sim_dt_raises(ctrl_dt):
    with pytest.raises(ConfigError, match="ctrl_dt_s"):
        step(HYDRONE, rest([1.0]), torch.zeros(1, 3), ctrl_dt, zero_noise(1))


def test_whole_multiples_of_sim_dt_are_accepted():
    assert HYDRONE.substeps(0.2) == 20 and HYDRONE.substeps(0.025 * 2) == 5 and HYDRONE.substeps(0.01) == 1


@pytest.mark.parametrize(
    ("build", "field"),
    [
        (lambda: HydroneParams(mass_kg=-1.0), "mass_kg"),
        (lambda: HydroneParams(volume_m3=0.0), "volume_m3"),
        (lambda: HydroneParams(drag_cda_m2=(0.1, -0.1, 0.1)), "drag_cda_m2"),
        (lambda: HydroneParams(added_mass_kg=(1.0, 1.0)), "added_mass_kg"),
        (lambda: HydroneParams(ventilation_dip=1.0), "ventilation_dip"),
        (lambda: HydroneParams(thrust_to_weight_air=0.9), "thrust_to_weight_air"),
        (lambda: HydroneParams(thrust_max_water_n=0.5), "thrust_max_water_n"),
        (lambda: HydroneParams(rho_water_kgpm3=1.0), "rho_water_kgpm3"),
        (lambda: KinematicParams(tau_s=0.0), "tau_s"),
        (lambda: CommandLimits(max_forward_mps=-0.3), "max_forward_mps"),
        (lambda: DynamicsConfig(model="gazebo"), "model"),
        (lambda: DynamicsConfig(sim_dt_s=-0.01), "sim_dt_s"),
        (lambda: DynamicsConfig(sim_dt_s=0.1), "sim_dt_s"),
    ],
)
def test_bad_parameters_raise_config_error_naming_the_field(build, field):
    with pytest.raises(ConfigError, match=field):
        build()


def test_toml_lists_become_tuples():
    p = HydroneParams(drag_cda_m2=[0.1, 0.1, 0.2])
    assert p.drag_cda_m2 == (0.1, 0.1, 0.2)
    hash(DynamicsConfig(hydrone=p))


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    substeps=st.integers(1, 40),
    tau_s=st.floats(0.05, 2.0),
    dt=st.sampled_from([0.005, 0.01, 0.02]),
)
def test_the_kinematic_closed_form_matches_its_substeps_one_by_one(seed, substeps, tau_s, dt):
    """The closed form of a control period against the naive loop of exact substeps, in float64."""
    from cuprl.sim.dynamics import KinematicParams, _kinematic_period, _kinematic_substep

    g = torch.Generator().manual_seed(seed)
    n = 32
    zero = torch.zeros(n, 3, dtype=torch.float64)
    body = BodyState(
        pos=torch.randn(n, 3, generator=g, dtype=torch.float64),
        yaw=(torch.rand(n, generator=g, dtype=torch.float64) * 2 - 1) * math.pi,
        vel=0.3 * torch.randn(n, 3, generator=g, dtype=torch.float64),
        yaw_rate=0.3 * torch.randn(n, generator=g, dtype=torch.float64),
        ctrl_integral=zero,
        wind=zero,
        current=zero,
    )
    command = action_to_command(torch.rand(n, 3, generator=g, dtype=torch.float64) * 2 - 1)
    p = KinematicParams(tau_s=tau_s)
    ref = body
    for _ in range(substeps):
        ref = _kinematic_substep(p, ref, command, dt)
    out = _kinematic_period(p, body, command, dt, substeps)
    for name in ("pos", "vel", "yaw_rate"):
        torch.testing.assert_close(getattr(out, name), getattr(ref, name), rtol=0, atol=1e-12)
    assert float(wrap_angle(out.yaw - ref.yaw).abs().max()) < 1e-12
    assert float(out.yaw.abs().max()) <= math.pi
