"""Rotor allocation (E1.3–E1.5)."""

import numpy as np
import pytest

import fpr


def e13_wrench(d, w):
    """E1.3 written out for the thesis's numbering (§1.1.1): going counter-clockwise about
    z_d from x_d (the bisector), rotors 2, 4, 1, 3 at 45°, 135°, 225°, 315°, on a square
    of side d (D1 and D3 adjacent): rotor j at (±d/2, ±d/2). Thrust k_t ω² along z_d,
    drag moment -spin_j k_d ω² about z_d (E1.2; spin +1: direct sense)."""
    h = d.arm / 2
    x = np.array([-h, h, h, -h])
    y = np.array([-h, h, -h, h])
    t = d.k_t * np.asarray(w)
    return np.array([0.0, 0.0, t.sum(), (y * t).sum(), -(x * t).sum(), -d.k_d * (np.array(d.spin) * w).sum()])


def test_omega_squared_solves_allocation(any_robot):
    """ω² for a requested wrench, checked against E1.3 written out (not fpr's Q)."""
    rng = np.random.default_rng(7)
    for d in any_robot.drones:
        # §1.1: rotors 1, 2 one way, 3, 4 the other (the Pelicans of E3.49: 1, 2 clockwise).
        assert tuple(d.spin) in ((1, 1, -1, -1), (-1, -1, 1, 1))
        for _ in range(5):
            w = rng.uniform(1e4, 5e5, 4)
            np.testing.assert_allclose(any_robot.wrench(d.name, w), e13_wrench(d, w), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(d.allocation @ w, e13_wrench(d, w), rtol=1e-12, atol=1e-12)
        f, m = 12.0, np.array([0.1, -0.2, 0.03])
        w = any_robot.omega_squared(d.index, f, m)
        assert w.shape == (4,)
        np.testing.assert_allclose(e13_wrench(d, w), [0, 0, f, *m], rtol=1e-12, atol=1e-12)
        # Rotor positions: the same square, from E1.3.
        h = d.arm / 2
        np.testing.assert_allclose(d.rotor_positions, [[-h, -h, 0], [h, h, 0], [h, -h, 0], [-h, h, 0]], atol=1e-15)


def test_batched_allocation(three):
    rng = np.random.default_rng(1)
    f = rng.uniform(5, 20, 7)
    m = rng.uniform(-0.1, 0.1, (7, 3))
    w = three.omega_squared("D2", f, m)
    assert w.shape == (7, 4)
    for i in range(7):
        np.testing.assert_array_equal(w[i], three.omega_squared(1, f[i], m[i]))
    wr = three.wrench(-2, w)
    assert wr.shape == (7, 6)
    np.testing.assert_allclose(wr[:, 2], f)
    np.testing.assert_allclose(wr[:, 3:], m, atol=1e-12)


def test_hover(three):
    d = three.drones[0]
    hover = d.mass * 9.81
    w = three.omega_squared(0, hover, [0, 0, 0])
    np.testing.assert_allclose(w, hover / (4 * d.k_t))


def test_bad_drone(three):
    with pytest.raises(ValueError, match="out of range"):
        three.omega_squared(3, 1.0, [0, 0, 0])
    with pytest.raises(ValueError, match="no drone named"):
        three.omega_squared("D9", 1.0, [0, 0, 0])
    with pytest.raises(ValueError):
        three.wrench(1.5, [0, 0, 0, 0])


def test_bad_shapes(three):
    with pytest.raises(fpr.DimensionError):
        three.omega_squared(0, 1.0, [0, 0])
    with pytest.raises(fpr.DimensionError):
        three.omega_squared(0, [1.0, 2.0], np.zeros((3, 3)))
    with pytest.raises(fpr.DimensionError):
        three.omega_squared(0, np.ones((2, 2)), np.zeros((2, 3)))
    with pytest.raises(fpr.DimensionError):
        three.wrench(0, [1, 2, 3])
    with pytest.raises(fpr.DimensionError):
        three.wrench(0, np.zeros((2, 3)))
