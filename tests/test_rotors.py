"""Rotor model and mixer: the allocation against r × F, exact inversion inside the limits, the
saturation priority (yaw, then roll/pitch, then thrust), first-order motor dynamics under RK4, and the
smooth mixer (close to the hard one inside, feasible, differentiable where the hard one is flat)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxquad.math.vector import Vector3
from jaxquad.plant.dynamics import Command
from jaxquad.plant.rotors import allocation, hover_speed, mix, motor_rate, plus_layout, wrench, x_layout
from jaxquad.sim.integrators import rk4_step

F64 = jnp.float64
RNG = np.random.RandomState(11)
# RotorPy's Crazyflie (rotorpy/vehicles/crazyflie_params.py), with an idle speed of 300 rad/s added
# so that both limits are non-trivial.
PARAMS = dict(arm_length=0.043, k_f=2.3e-8, k_m=7.8e-10, time_constant=0.072, speed_min=300.0, speed_max=2500.0)
LAYOUTS = {"x": x_layout(**PARAMS), "plus": plus_layout(**PARAMS)}
F_MIN, F_MAX = PARAMS["k_f"] * PARAMS["speed_min"] ** 2, PARAMS["k_f"] * PARAMS["speed_max"] ** 2
TOL = 1e-12 * F_MAX  # rounding of a force [N]

mix_hard = jax.jit(mix)
mix_smooth = jax.jit(mix, static_argnums=2)


def command(u):
    """Command from u = (ℑ, τx, τy, τz)."""
    u = jnp.asarray(u)
    return Command(thrust=u[0], torque=Vector3(u[1], u[2], u[3]))


def as_array(c):
    return np.array([float(c.thrust), float(c.torque.x), float(c.torque.y), float(c.torque.z)])


def forces(rotors, speeds):
    return float(rotors.k_f) * np.asarray(speeds) ** 2


def feasible(f):
    return np.all(f >= F_MIN - TOL) and np.all(f <= F_MAX + TOL)


def hover_command(torque):
    return np.concatenate([[4.0 * F_MAX * 0.45], torque])


# --- the model ----------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_allocation_is_the_sum_of_rotor_wrenches(layout):
    """Each column of A is (1, r_i × (0, 0, −1), spin_i k_m/k_f), computed here with numpy's cross."""
    rotors = LAYOUTS[layout]
    a = np.asarray(allocation(rotors))
    for i in range(4):
        r = np.array([float(rotors.arm_x[i]), float(rotors.arm_y[i]), 0.0])
        moment = np.cross(r, [0.0, 0.0, -1.0])
        expected = [1.0, moment[0], moment[1], float(rotors.spin[i]) * PARAMS["k_m"] / PARAMS["k_f"]]
        np.testing.assert_allclose(a[:, i], expected, rtol=1e-15, atol=1e-18)
    np.testing.assert_allclose(
        np.hypot(np.asarray(rotors.arm_x), np.asarray(rotors.arm_y)), PARAMS["arm_length"], rtol=1e-15
    )
    assert np.sum(np.asarray(rotors.spin)) == 0.0


def test_x_layout_order_and_spins():
    """Front-right, rear-right, rear-left, front-left; the diagonal pairs spin the same way."""
    rotors = LAYOUTS["x"]
    np.testing.assert_array_equal(np.sign(np.asarray(rotors.arm_x)), [1, -1, -1, 1])
    np.testing.assert_array_equal(np.sign(np.asarray(rotors.arm_y)), [1, 1, -1, -1])
    spin = np.asarray(rotors.spin)
    assert spin[0] == spin[2] and spin[1] == spin[3] and spin[0] == -spin[1]


def test_hover_speed_holds_the_weight():
    rotors = LAYOUTS["x"]
    mass, gravity = jnp.asarray(0.03, F64), jnp.asarray(9.81, F64)
    w = hover_speed(rotors, mass, gravity)
    c = wrench(rotors, jnp.full(4, w))
    np.testing.assert_allclose(float(c.thrust), 0.03 * 9.81, rtol=1e-14)
    np.testing.assert_allclose(as_array(c)[1:], 0.0, atol=1e-18)


# --- exact inversion ----------------------------------------------------------------------------


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_mixer_inverts_the_allocation_inside_the_limits(layout):
    """Commands made from random rotor thrusts strictly inside the limits come back exactly."""
    rotors = LAYOUTS[layout]
    a = np.asarray(allocation(rotors))
    for f in RNG.uniform(F_MIN * 1.01, F_MAX * 0.99, (50, 4)):
        u = a @ f
        speeds, saturation = mix_hard(rotors, command(u))
        np.testing.assert_allclose(as_array(wrench(rotors, speeds)), u, rtol=1e-10, atol=1e-10 * np.abs(u).max())
        np.testing.assert_allclose(forces(rotors, speeds), f, rtol=1e-10)
        assert float(saturation) == 0.0


# --- saturation priority --------------------------------------------------------------------------


def yaw_interval(base, yaw):
    """The interval of α ∈ [0, 1] with base + α·yaw inside the limits, by brute force on a fine grid
    refined by bisection at both ends (numpy); None when it is empty."""
    alphas = np.linspace(0.0, 1.0, 2001)
    ok = [feasible(base + a * yaw) for a in alphas]
    if not any(ok):
        return None
    first, last = ok.index(True), len(ok) - 1 - ok[::-1].index(True)
    return (
        bisect(lambda a: feasible(base + a * yaw), alphas[max(first - 1, 0)], alphas[first], rising=True),
        bisect(lambda a: feasible(base + a * yaw), alphas[last], alphas[min(last + 1, 2000)], rising=False),
    )


def bisect(ok, low, high, rising):
    """The switch point of a predicate on [low, high]: false→true (rising) or true→false."""
    if ok(low) == ok(high):
        return low if rising else high
    for _ in range(60):
        mid = 0.5 * (low + high)
        if ok(mid) == rising:
            high = mid
        else:
            low = mid
    return high if rising else low


def largest_roll_pitch_scale(base, roll_pitch, yaw):
    """Largest β ∈ [0, 1] for which some α ∈ [0, 1] is feasible (bisection on β)."""
    ok = lambda beta: yaw_interval(base + beta * roll_pitch, yaw) is not None
    return 1.0 if ok(1.0) else bisect(ok, 0.0, 1.0, rising=False)


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_too_much_yaw_keeps_thrust_and_roll_pitch_and_gets_the_largest_yaw(layout):
    rotors = LAYOUTS[layout]
    m = np.linalg.inv(np.asarray(allocation(rotors)))
    for _ in range(10):
        u = hover_command([RNG.uniform(-1, 1) * 2e-3, RNG.uniform(-1, 1) * 2e-3, RNG.choice([-1, 1]) * 0.05])
        speeds, saturation = mix_hard(rotors, command(u))
        out, f = as_array(wrench(rotors, speeds)), forces(rotors, speeds)
        np.testing.assert_allclose(out[:3], u[:3], rtol=1e-10)
        alpha = out[3] / u[3]
        expected = yaw_interval(m[:, :3] @ u[:3], m[:, 3] * u[3])[1]
        assert 0.0 < alpha < 1.0 and float(saturation) == 1.0
        np.testing.assert_allclose(alpha, expected, rtol=1e-9)
        assert feasible(f) and np.min(np.minimum(np.abs(f - F_MIN), np.abs(f - F_MAX))) < 1e-9 * F_MAX


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_too_much_roll_keeps_the_thrust_and_the_torque_direction(layout):
    rotors = LAYOUTS[layout]
    m = np.linalg.inv(np.asarray(allocation(rotors)))
    u = hover_command([0.05, -0.02, 1e-3])
    speeds, saturation = mix_hard(rotors, command(u))
    out, f = as_array(wrench(rotors, speeds)), forces(rotors, speeds)
    np.testing.assert_allclose(out[0], u[0], rtol=1e-12)
    beta = out[1] / u[1]
    np.testing.assert_allclose(out[2] / u[2], beta, rtol=1e-10)
    np.testing.assert_allclose(
        beta, largest_roll_pitch_scale(m[:, 0] * u[0], m[:, 1:3] @ u[1:3], m[:, 3] * u[3]), rtol=1e-9
    )
    assert 0.0 < beta < 1.0 and float(saturation) == 1.0 and feasible(f)
    interval = yaw_interval(m[:, 0] * u[0] + beta * (m[:, 1:3] @ u[1:3]), m[:, 3] * u[3])
    np.testing.assert_allclose(out[3] / u[3], interval[1], rtol=1e-8, atol=1e-8)  # yaw gets what is left


@pytest.mark.parametrize("thrust, expected", [(10.0 * F_MAX, 4.0 * F_MAX), (0.0, 4.0 * F_MIN)])
def test_thrust_beyond_the_limits_is_clipped(thrust, expected):
    rotors = LAYOUTS["x"]
    speeds, saturation = mix_hard(rotors, command([thrust, 1e-3, 0.0, 0.0]))
    out = as_array(wrench(rotors, speeds))
    np.testing.assert_allclose(out[0], expected, rtol=1e-12)
    np.testing.assert_allclose(out[1:], 0.0, atol=1e-12)  # at a thrust limit no rotor can move
    assert float(saturation) == 1.0


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_mixer_is_continuous_across_the_edge_of_the_feasible_set(layout):
    """Along a ray of commands from hover into roll/pitch and yaw saturation, the rotor thrusts move by
    at most a small multiple of the unsaturated step: no jump where a limit starts to act."""
    rotors = LAYOUTS[layout]
    torque = np.array([0.03, -0.02, 0.04])
    unsaturated_step = np.abs(np.linalg.inv(np.asarray(allocation(rotors)))[:, 1:] @ torque).max()
    steps = np.linspace(0.0, 1.0, 801)
    f = np.array([forces(rotors, mix_hard(rotors, command(hover_command(s * torque)))[0]) for s in steps])
    assert np.abs(np.diff(f, axis=0)).max() < 2.0 * unsaturated_step * (steps[1] - steps[0])
    assert float(mix_hard(rotors, command(hover_command(torque)))[1]) == 1.0  # the ray does saturate


# --- motor dynamics --------------------------------------------------------------------------------


def test_motor_step_response_is_first_order_with_the_time_constant():
    rotors = LAYOUTS["x"]
    tau = PARAMS["time_constant"]
    w0, w_c = jnp.asarray([300.0, 2500.0, 1200.0, 1800.0], F64), jnp.asarray([2000.0, 500.0, 1200.0, 2400.0], F64)
    steps_per_tau, n_tau = 100, 5
    dt = jnp.asarray(tau / steps_per_tau, F64)

    def step(w, i):
        w_next, _ = rk4_step(lambda w, t: (motor_rate(rotors, w, w_c), None), w, i * dt, dt)
        return w_next, w_next

    _, history = jax.lax.scan(step, w0, jnp.arange(steps_per_tau * n_tau, dtype=F64))
    t = (np.arange(1, steps_per_tau * n_tau + 1) * float(dt))[:, None]
    exact = np.asarray(w_c) + np.asarray(w0 - w_c) * np.exp(-t / tau)
    np.testing.assert_allclose(np.asarray(history), exact, rtol=0, atol=1e-8 * float(jnp.max(jnp.abs(w0 - w_c))))
    fraction = (np.asarray(history[steps_per_tau - 1]) - np.asarray(w0))[:2] / np.asarray(w_c - w0)[:2]
    np.testing.assert_allclose(fraction, 1.0 - np.exp(-1.0), rtol=1e-8)  # 63.2 % at t = τ


# --- the smooth mixer -------------------------------------------------------------------------------


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_smooth_mixer_equals_the_hard_one_far_from_the_limits(layout):
    rotors = LAYOUTS[layout]
    a = np.asarray(allocation(rotors))
    for f in RNG.uniform(0.3 * F_MAX, 0.7 * F_MAX, (20, 4)):
        c = command(a @ f)
        hard, _ = mix_hard(rotors, c)
        smooth, _ = mix_smooth(rotors, c, 1e-3)
        np.testing.assert_allclose(np.asarray(smooth), np.asarray(hard), rtol=1e-6)


@pytest.mark.parametrize("width", [1e-3, 0.05, 0.3])
def test_smooth_mixer_stays_within_the_limits(width):
    rotors = LAYOUTS["x"]
    for _ in range(100):
        u = np.array([RNG.uniform(-0.5, 5.0) * F_MAX, *(RNG.uniform(-1, 1, 2) * 0.02), RNG.uniform(-1, 1) * 0.05])
        speeds, _ = mix_smooth(rotors, command(u), width)
        assert np.all(np.isfinite(np.asarray(speeds))) and feasible(forces(rotors, speeds))


def test_smooth_mixer_keeps_a_gradient_where_the_hard_one_is_flat():
    """Beyond 4 f_max the hard thrust clip has zero derivative; the smooth clamp does not."""
    rotors = LAYOUTS["x"]

    def thrust_out(thrust, width):
        return wrench(rotors, mix(rotors, Command(thrust, Vector3.full(0.0, F64)), width)[0]).thrust

    saturated = jnp.asarray(4.0 * F_MAX * 1.02, F64)
    slope = jax.jit(jax.grad(thrust_out), static_argnums=1)
    assert float(slope(saturated, 0.0)) == 0.0
    assert 1e-6 < float(slope(saturated, 0.05)) < 1.0


def test_smooth_mixer_gradients_match_finite_differences():
    """Inside, at a saturated roll/pitch/yaw and at a saturated thrust."""
    rotors = LAYOUTS["x"]
    speeds = jax.jit(lambda u: mix(rotors, command(u), 0.05)[0])
    for u in (
        hover_command([0.004, -0.003, 0.002]),
        hover_command([0.05, -0.02, 0.03]),
        np.array([4.1 * F_MAX, 1e-3, 2e-3, -1e-3]),
    ):
        check_grads(speeds, (jnp.asarray(u, F64),), order=1, modes=("fwd", "rev"), eps=1e-7, rtol=1e-5)


def test_mixer_is_finite_at_zero_thrust_with_no_idle_speed():
    """w = √(f/k_f) at f = 0: values and gradients stay finite (smooth.safe_sqrt)."""
    rotors = x_layout(**{**PARAMS, "speed_min": 0.0})
    zero = jnp.zeros(4, F64)
    for width in (0.0, 0.05):
        speeds, _ = mix_smooth(rotors, command(zero), width)
        grad = jax.jit(jax.grad(lambda u, w=width: jnp.sum(mix(rotors, command(u), w)[0])))(zero)  # NaN would spread
        assert np.all(np.isfinite(np.asarray(speeds))) and np.all(np.isfinite(np.asarray(grad)))
    np.testing.assert_array_equal(np.asarray(mix_hard(rotors, command(zero))[0]), np.zeros(4))


def test_mixer_batches_and_keeps_the_dtype():
    """vmap over a batch of commands; float32 in, float32 out."""
    rotors = x_layout(**PARAMS, dtype=jnp.float32)
    u = jnp.asarray(np.stack([hover_command([0.0, 0.0, 0.0]), hover_command([0.05, 0.0, 0.0])]), jnp.float32)
    speeds, saturation = jax.jit(jax.vmap(lambda u: mix(rotors, command(u))))(u)
    assert speeds.shape == (2, 4) and speeds.dtype == jnp.float32 and saturation.dtype == jnp.float32
    np.testing.assert_array_equal(np.asarray(saturation), [0.0, 1.0])
