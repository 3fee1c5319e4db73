"""Rotor allocation (E1.3–E1.5)."""

import numpy as np
import pytest

import fpr


def test_omega_squared_solves_allocation(any_robot):
    for d in any_robot.drones:
        f, m = 12.0, np.array([0.1, -0.2, 0.03])
        w = any_robot.omega_squared(d.index, f, m)
        assert w.shape == (4,)
        np.testing.assert_allclose(w, np.linalg.solve(d.allocation[2:], [f, *m]), rtol=1e-12)
        wr = any_robot.wrench(d.name, w)
        assert wr.shape == (6,)
        np.testing.assert_allclose(wr, [0, 0, f, *m], atol=1e-9)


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
