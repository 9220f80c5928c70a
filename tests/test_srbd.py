import numpy as np
import pytest
from scipy.linalg import expm

from quad.control import srbd
from quad.reference.plain import a_power, free_response


def test_continuous_a_blocks_follow_eq6():
    yaw = 0.4
    a = srbd.continuous_a(yaw)
    np.testing.assert_allclose(a[0:3, 6:9], srbd.rot_z(yaw).T)   # d Theta / dt = R_z^T w
    np.testing.assert_allclose(a[3:6, 9:12], np.eye(3))           # d p / dt = v
    assert a[11, 12] == -1.0                                      # d v_z / dt = ... - g
    mask = np.ones_like(a, dtype=bool)
    mask[0:3, 6:9] = mask[3:6, 9:12] = False
    mask[11, 12] = False
    assert np.all(a[mask] == 0.0)


def test_continuous_b_blocks_follow_eq6():
    rng = np.random.default_rng(1)
    r = rng.normal(size=(4, 3))
    yaw, mass = -0.7, 12.0
    inertia = np.diag([0.2, 0.5, 0.6])
    b = srbd.continuous_b(r, yaw, mass, inertia)
    rz = srbd.rot_z(yaw)
    inv_i_w = np.linalg.inv(rz @ inertia @ rz.T)
    for leg in range(4):
        cols = slice(3 * leg, 3 * leg + 3)
        f = rng.normal(size=3)
        np.testing.assert_allclose(b[6:9, cols] @ f, inv_i_w @ np.cross(r[leg], f))  # I^-1 (r x f)
        np.testing.assert_allclose(b[9:12, cols], np.eye(3) / mass)
    assert np.all(b[0:6] == 0.0) and np.all(b[12] == 0.0)


def test_skew_is_cross_product():
    rng = np.random.default_rng(2)
    a, c = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(srbd.skew(a) @ c, np.cross(a, c))


@pytest.mark.parametrize("yaw", [0.0, 0.3, -2.5])
def test_discretisation_matches_expm(yaw):
    rng = np.random.default_rng(3)
    dt = 0.0234
    a = srbd.continuous_a(yaw)
    b = srbd.continuous_b(rng.normal(size=(4, 3)) * 0.3, yaw, 15.0, np.diag([0.19, 0.49, 0.53]))
    block = np.zeros((25, 25))
    block[:13, :13], block[:13, 13:] = a, b
    e = expm(block * dt)
    a_d, b_d = srbd.discretise(a, b, dt)
    np.testing.assert_allclose(a_d, e[:13, :13], atol=1e-12)
    np.testing.assert_allclose(b_d, e[:13, 13:], atol=1e-12)
    powers = a_power(a, dt, np.arange(5))
    for k in range(5):
        np.testing.assert_allclose(powers[k], np.linalg.matrix_power(a_d, k), atol=1e-12)
    x0 = rng.normal(size=13)
    np.testing.assert_allclose(free_response(a, dt, x0, 4), powers[1:] @ x0, atol=1e-12)


def test_gravity_pulls_down():
    a_d, _ = srbd.discretise(srbd.continuous_a(0.0), np.zeros((13, 12)), 0.1)
    x = np.zeros(13)
    x[12] = 9.81
    x1 = a_d @ x
    assert x1[11] == pytest.approx(-0.981)
    assert x1[5] == pytest.approx(-0.5 * 9.81 * 0.01)
