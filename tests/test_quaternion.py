"""Quaternion algebra: identities, and agreement with scipy.spatial.transform.Rotation.

Samples: random unit quaternions and near-identity ones (rotation angles 1e-8 to 1e-3 rad),
from a seeded NumPy generator. SciPy stores quaternions scalar last, ``[q1, q2, q3, q0]``.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, components
from scipy.spatial.transform import Rotation

from jaxquad.math import quaternion as quat
from jaxquad.math.quaternion import Quaternion

F64 = jnp.float64
TOL = 1e-12
N = 200


def _random_unit(rng, n):
    q = rng.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _random_axes(rng, n):
    a = rng.standard_normal((n, 3))
    return a / np.linalg.norm(a, axis=1, keepdims=True)


def _near_identity(rng, n):
    """Unit quaternions of rotations by 1e-8..1e-3 rad (log-uniform), with either sign of q0."""
    angles = 10.0 ** rng.uniform(-8.0, -3.0, n)
    axes = _random_axes(rng, n)
    q = np.concatenate([np.cos(angles / 2)[:, None], np.sin(angles / 2)[:, None] * axes], axis=1)
    return q * rng.choice([-1.0, 1.0], (n, 1)), angles


def _skew(v):
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _to_scipy(q):
    """Scalar-first (n, 4) -> scipy's scalar-last order."""
    return np.asarray(q)[..., [1, 2, 3, 0]]


RNG = np.random.RandomState(20240601)
SAMPLES = {"random": _random_unit(RNG, N), "near_identity": _near_identity(RNG, N)[0]}
KINDS = list(SAMPLES)


def _batch(fn, *args):
    """``fn`` over N samples: (N, 4) arrays enter as Quaternions, (N, 3) as Vector3s; results leave as arrays."""
    return np.asarray(arrays(jax.jit(fn)(*[components(a) for a in args])))


def _pure(v):
    """``[0, v]`` of a Vector3."""
    return Quaternion.from_parts(jnp.zeros_like(v.x), v)


def _others(kind, seed):
    """A second and third independent sample set of the same kind."""
    rng = np.random.RandomState(seed)
    if kind == "random":
        return _random_unit(rng, N), _random_unit(rng, N)
    return _near_identity(rng, N)[0], _near_identity(rng, N)[0]


@pytest.mark.parametrize("kind", KINDS)
def test_multiply_is_associative(kind):
    p = SAMPLES[kind]
    q, r = _others(kind, 1)
    left = _batch(lambda p, q, r: quat.multiply(quat.multiply(p, q), r), p, q, r)
    right = _batch(lambda p, q, r: quat.multiply(p, quat.multiply(q, r)), p, q, r)
    np.testing.assert_allclose(left, right, rtol=0, atol=TOL)


def test_multiply_follows_hamilton_rules():
    """ij = k, jk = i, ki = j, i² = −1 (scalar first)."""
    one, i, j, k = (np.eye(4)[n] for n in range(4))
    m = lambda a, b: np.asarray(arrays(quat.multiply(components(a), components(b))))
    np.testing.assert_array_equal(m(i, j), k)
    np.testing.assert_array_equal(m(j, k), i)
    np.testing.assert_array_equal(m(k, i), j)
    np.testing.assert_array_equal(m(j, i), -k)
    np.testing.assert_array_equal(m(i, i), -one)


@pytest.mark.parametrize("kind", KINDS)
def test_conjugate_is_the_inverse(kind):
    q = SAMPLES[kind]
    identity = np.tile([1.0, 0.0, 0.0, 0.0], (N, 1))
    np.testing.assert_allclose(_batch(lambda q: quat.multiply(q, quat.conjugate(q)), q), identity, rtol=0, atol=TOL)
    np.testing.assert_allclose(_batch(lambda q: quat.multiply(quat.conjugate(q), q), q), identity, rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_rotation_matrix_is_a_rotation(kind):
    r = _batch(quat.rotation_matrix, SAMPLES[kind])
    np.testing.assert_allclose(np.einsum("nji,njk->nik", r, r), np.tile(np.eye(3), (N, 1, 1)), rtol=0, atol=TOL)
    np.testing.assert_allclose(np.linalg.det(r), np.ones(N), rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_rotation_matrix_of_product_is_product_of_matrices(kind):
    p = SAMPLES[kind]
    q, _ = _others(kind, 2)
    r_pq = _batch(lambda p, q: quat.rotation_matrix(quat.multiply(p, q)), p, q)
    r_p, r_q = _batch(quat.rotation_matrix, p), _batch(quat.rotation_matrix, q)
    np.testing.assert_allclose(r_pq, r_p @ r_q, rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_rotate_and_thrust_direction_agree_with_the_matrix(kind):
    q = SAMPLES[kind]
    v = np.random.RandomState(3).standard_normal((N, 3))
    r = _batch(quat.rotation_matrix, q)
    np.testing.assert_allclose(_batch(quat.rotate, q, v), np.einsum("nij,nj->ni", r, v), rtol=0, atol=TOL)
    np.testing.assert_allclose(_batch(quat.thrust_direction, q), r[:, :, 2], rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_rotate_is_the_sandwich_product(kind):
    """``R(Q) v = vec(Q ⊗ [0, v] ⊗ Q*)``: Q maps body vectors to inertial ones."""
    q = SAMPLES[kind]
    v = np.random.RandomState(4).standard_normal((N, 3))
    sandwich = _batch(lambda q, v: quat.multiply(quat.multiply(q, _pure(v)), quat.conjugate(q)), q, v)
    np.testing.assert_allclose(sandwich[:, 0], np.zeros(N), rtol=0, atol=TOL)
    np.testing.assert_allclose(_batch(quat.rotate, q, v), sandwich[:, 1:], rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_kinematics(kind):
    """``Q̇ = ½ Q ⊗ [0, ω]``; it keeps ‖Q‖ (2 Q·Q̇ = 0) and gives ``Ṙ = R [ω]×``."""
    q = SAMPLES[kind]
    omega = 3.0 * np.random.RandomState(6).standard_normal((N, 3))
    q_dot = _batch(quat.kinematics, q, omega)
    product = _batch(lambda q, w: quat.multiply(q, _pure(w)).scale(0.5), q, omega)
    np.testing.assert_allclose(q_dot, product, rtol=0, atol=TOL)
    np.testing.assert_allclose(2.0 * np.sum(q * q_dot, axis=1), np.zeros(N), rtol=0, atol=TOL)

    def r_dot(q, w):
        return jax.jvp(quat.rotation_matrix, (q,), (quat.kinematics(q, w),))[1]

    r = _batch(quat.rotation_matrix, q)
    expected = np.stack([r[n] @ _skew(omega[n]) for n in range(N)])
    np.testing.assert_allclose(_batch(r_dot, q, omega), expected, rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_matches_scipy_matrix_and_composition(kind):
    p = SAMPLES[kind]
    q, _ = _others(kind, 7)
    rp, rq = Rotation.from_quat(_to_scipy(p)), Rotation.from_quat(_to_scipy(q))
    np.testing.assert_allclose(_batch(quat.rotation_matrix, p), rp.as_matrix(), rtol=0, atol=TOL)
    composed = _batch(lambda p, q: quat.rotation_matrix(quat.multiply(p, q)), p, q)
    np.testing.assert_allclose(composed, (rp * rq).as_matrix(), rtol=0, atol=TOL)
    # The product itself, up to the sign that scipy's canonical form may flip.
    pq = _batch(quat.multiply, p, q)
    scipy_pq = (rp * rq).as_quat()[:, [3, 0, 1, 2]]
    sign = np.sign(np.sum(pq * scipy_pq, axis=1, keepdims=True))
    np.testing.assert_allclose(pq, sign * scipy_pq, rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_from_axis_angle_matches_scipy_rotvec(kind):
    rng = np.random.RandomState(8)
    axes = rng.standard_normal((N, 3))  # not normalised: from_axis_angle normalises
    if kind == "random":
        angles = rng.uniform(-2.0 * np.pi, 2.0 * np.pi, N)
    else:
        angles = _near_identity(rng, N)[1]
    rotvec = axes / np.linalg.norm(axes, axis=1, keepdims=True) * angles[:, None]
    q = _batch(quat.from_axis_angle, axes, angles)
    reference = Rotation.from_rotvec(rotvec)
    np.testing.assert_allclose(_batch(quat.rotation_matrix, q), reference.as_matrix(), rtol=0, atol=TOL)
    # Both are [cos(α/2), sin(α/2) n], with the same sign also for |α| > π.
    np.testing.assert_allclose(q, reference.as_quat()[:, [3, 0, 1, 2]], rtol=0, atol=TOL)


@pytest.mark.parametrize("kind", KINDS)
def test_angle(kind):
    q = SAMPLES[kind]
    angle = _batch(quat.angle, q)
    np.testing.assert_allclose(angle, Rotation.from_quat(_to_scipy(q)).magnitude(), rtol=TOL, atol=TOL)
    # 2 arccos|q0| is ill-conditioned where |q0| -> 1 (d arccos/dx = −1/√(1−x²)): an error of one
    # ulp in q0 moves it by about 2 ulp/‖q‖, bounded by √(8 ulp) ≈ 4e-8 rad at the identity.
    arccos = 2.0 * np.arccos(np.minimum(np.abs(q[:, 0]), 1.0))
    ulp = np.finfo(np.float64).eps
    bound = TOL + np.minimum(4.0 * ulp / np.linalg.norm(q[:, 1:], axis=1), np.sqrt(8.0 * ulp))
    assert np.all(np.abs(angle - arccos) <= bound)


def test_angle_of_near_identity_rotations_is_accurate():
    """The atan2 form keeps full relative precision near the identity, where arccos cannot."""
    q, angles = _near_identity(np.random.RandomState(9), N)
    np.testing.assert_allclose(_batch(quat.angle, q), angles, rtol=TOL, atol=0)
    assert np.all(np.isfinite(_batch(jax.vmap(jax.grad(quat.angle)), q)))
    assert np.all(np.isfinite(arrays(jax.grad(quat.angle)(components([1.0, 0.0, 0.0, 0.0])))))


def test_about_z():
    yaws = np.random.RandomState(10).uniform(-2.0 * np.pi, 2.0 * np.pi, N)
    q = _batch(quat.about_z, yaws)
    e3 = np.tile([0.0, 0.0, 1.0], (N, 1))
    np.testing.assert_allclose(q, _batch(quat.from_axis_angle, e3, yaws), rtol=0, atol=TOL)
    c, s = np.cos(yaws), np.sin(yaws)
    zero, one = np.zeros(N), np.ones(N)
    expected = np.stack([np.stack([c, -s, zero], 1), np.stack([s, c, zero], 1), np.stack([zero, zero, one], 1)], 1)
    np.testing.assert_allclose(_batch(quat.rotation_matrix, q), expected, rtol=0, atol=TOL)
    np.testing.assert_allclose(
        _batch(quat.rotation_matrix, q), Rotation.from_euler("z", yaws[:, None]).as_matrix(), rtol=0, atol=TOL
    )


def test_normalize():
    rng = np.random.RandomState(11)
    q = rng.standard_normal((N, 4)) * 10.0 ** rng.uniform(-3, 3, (N, 1))
    unit = _batch(quat.normalize, q)
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), np.ones(N), rtol=0, atol=TOL)
    np.testing.assert_allclose(unit, q / np.linalg.norm(q, axis=1, keepdims=True), rtol=0, atol=TOL)
    zero = components(np.zeros(4))
    np.testing.assert_array_equal(arrays(quat.normalize(zero)), [1.0, 0.0, 0.0, 0.0])
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(jax.jacobian(quat.normalize)(zero)))
