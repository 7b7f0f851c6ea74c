"""ZYX Euler angles against the quaternion truth: conversions, kinematics W(η), W⁻¹ and gimbal lock."""

import jax
import jax.numpy as jnp
import numpy as np
from components import arrays, components

from jaxquad.math import euler
from jaxquad.math import quaternion as quat


def _random_angles(rng, count, max_pitch):
    """Euler angles with φ, ψ uniform in (−π, π) and |θ| < max_pitch [rad]."""
    return [
        components(
            np.array([rng.uniform(-np.pi, np.pi), rng.uniform(-max_pitch, max_pitch), rng.uniform(-np.pi, np.pi)])
        )
        for _ in range(count)
    ]


def _about(axis, angle):
    return quat.from_axis_angle(components(np.eye(3)[axis]), angle)


def test_to_quaternion_is_the_product_of_the_three_axis_rotations():
    """Q(η) = Qz(ψ) ⊗ Qy(θ) ⊗ Qx(φ), i.e. R = Rz(ψ) Ry(θ) Rx(φ)."""
    for eta in _random_angles(np.random.default_rng(0), 20, np.pi / 2):
        expected = quat.multiply(_about(2, eta.z), quat.multiply(_about(1, eta.y), _about(0, eta.x)))
        np.testing.assert_allclose(arrays(euler.to_quaternion(eta)), arrays(expected), rtol=0, atol=1e-14)


def test_round_trips_away_from_gimbal_lock():
    """from_quaternion ∘ to_quaternion = id on η, and to_quaternion ∘ from_quaternion = ±id on Q."""
    rng = np.random.default_rng(1)
    for eta in _random_angles(rng, 50, np.radians(89.0)):
        np.testing.assert_allclose(
            arrays(euler.from_quaternion(euler.to_quaternion(eta))), arrays(eta), rtol=0, atol=1e-12
        )
    checked = 0
    for _ in range(100):
        q = quat.normalize(components(rng.normal(size=4)))
        if abs(float(euler.from_quaternion(q).y)) > np.radians(89.0):
            continue
        back = euler.to_quaternion(euler.from_quaternion(q))
        sign = np.sign(float(quat.multiply(quat.conjugate(q), back).w))
        np.testing.assert_allclose(sign * arrays(back), arrays(q), rtol=0, atol=1e-12)
        checked += 1
    assert checked > 80


def test_angles_do_not_change_when_the_quaternion_is_scaled():
    """The angles are homogeneous of degree 0 in Q, so the tangent along Q̇ needs no renormalisation."""
    q = quat.normalize(components(np.random.default_rng(2).normal(size=4)))
    np.testing.assert_allclose(
        arrays(euler.from_quaternion(q.scale(3.7))), arrays(euler.from_quaternion(q)), rtol=0, atol=1e-14
    )


def test_euler_kinematics_agree_with_the_quaternion_truth_away_from_the_singularity():
    """W(η) ω = d/dt from_quaternion(Q) along Q̇ = ½ Q ⊗ [0, ω], at |θ| < 80°, to 1e-10."""
    rng = np.random.default_rng(3)
    for eta in _random_angles(rng, 50, np.radians(80.0)):
        q = euler.to_quaternion(eta)
        omega = components(rng.uniform(-3.0, 3.0, 3))
        angles, rates = jax.jvp(euler.from_quaternion, (q,), (quat.kinematics(q, omega),))
        np.testing.assert_allclose(arrays(euler.euler_rates(angles, omega)), arrays(rates), rtol=0, atol=1e-10)
        np.testing.assert_allclose(arrays(euler.body_rates(angles, rates)), arrays(omega), rtol=0, atol=1e-10)


def test_inverse_rate_matrix_is_the_inverse():
    """W⁻¹ W = I for |θ| < 89°."""
    for eta in _random_angles(np.random.default_rng(4), 30, np.radians(89.0)):
        w = np.stack([arrays(row) for row in euler.rate_matrix(eta)])
        w_inv = np.stack([arrays(row) for row in euler.inverse_rate_matrix(eta)])
        np.testing.assert_allclose(w_inv @ w, np.eye(3), rtol=0, atol=1e-10)


def test_rate_matrix_grows_like_one_over_cos_pitch():
    """‖W‖_F² = 1 + 2/cos²θ, so cos θ ‖W‖_F → √2 as θ → 90°, while W⁻¹ stays bounded."""
    for gap in [1e-1, 1e-3, 1e-5, 1e-7]:
        theta = np.pi / 2 - gap
        eta = components(np.array([0.3, theta, -1.0]))
        norm_w = np.linalg.norm(np.stack([arrays(row) for row in euler.rate_matrix(eta)]))
        np.testing.assert_allclose(norm_w, np.sqrt(1.0 + 2.0 / np.cos(theta) ** 2), rtol=1e-8)
        norm_inv = np.linalg.norm(np.stack([arrays(row) for row in euler.inverse_rate_matrix(eta)]))
        np.testing.assert_allclose(norm_inv, np.sqrt(3.0), rtol=1e-12)
    np.testing.assert_allclose(np.cos(theta) * norm_w, np.sqrt(2.0), rtol=1e-8)


def test_angles_and_their_gradient_are_finite_at_gimbal_lock():
    """At θ = ±90° exactly, φ and ψ are not defined: the values and the Jacobian stay finite."""
    for sign in (1.0, -1.0):
        q = _about(1, jnp.asarray(sign * np.pi / 2))
        eta = euler.from_quaternion(q)
        np.testing.assert_allclose(float(eta.y), sign * np.pi / 2, atol=1e-7)
        jac = jax.jacobian(lambda c: euler.from_quaternion(quat.Quaternion.from_array(c)).stack())(q.stack())
        assert np.all(np.isfinite(arrays(eta))) and np.all(np.isfinite(jac))


def test_wrap_maps_to_the_half_open_interval():
    """wrap(a) ∈ (−π, π], wrap(a + 2πk) = wrap(a), wrap(±π) = π, and its derivative is 1."""
    angles = jnp.asarray(np.random.default_rng(5).uniform(-20.0, 20.0, 200))
    wrapped = np.asarray(euler.wrap(angles))
    assert np.all(wrapped > -np.pi) and np.all(wrapped <= np.pi)
    np.testing.assert_allclose(np.cos(wrapped), np.cos(np.asarray(angles)), atol=1e-12)
    np.testing.assert_allclose(np.asarray(euler.wrap(angles + 6.0 * np.pi)), wrapped, atol=1e-12)
    assert float(euler.wrap(jnp.asarray(np.pi))) == np.pi and float(euler.wrap(jnp.asarray(-np.pi))) == np.pi
    assert float(jax.grad(euler.wrap)(jnp.asarray(7.0))) == 1.0
