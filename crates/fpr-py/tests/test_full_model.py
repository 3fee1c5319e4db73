"""Full-system model (E3.38–E3.48) of the two-drone robots against numpy checks."""

import numpy as np
import pytest

import fpr
from conftest import Q3, sample_state, vee

H = 1e-6
G = 9.81


@pytest.fixture(params=["two", "proto"])
def rigid(request):
    return request.getfixturevalue(request.param)


def energies(robot, q, qd):
    """Kinetic and potential energy of every body, from finite differences of kinematics."""
    kin = robot.kinematics(q)
    kp, km = robot.kinematics(q + H * qd), robot.kinematics(q - H * qd)
    v_com = (kp.com_positions - km.com_positions) / (2 * H)
    rdot = (kp.rotations - km.rotations) / (2 * H)
    t = u = 0.0
    for b, m in enumerate(robot.body_masses):
        if m == 0:
            continue
        w = vee(rdot[b] @ kin.rotations[b].T)
        inertia = kin.rotations[b] @ robot.body_inertias[b] @ kin.rotations[b].T
        t += 0.5 * m * v_com[b] @ v_com[b] + 0.5 * w @ inertia @ w
        u += m * G * kin.com_positions[b, 2]
    return t, u


def test_shapes(rigid):
    q, qd = sample_state(rigid)
    f = rigid.full_model(q, qd)
    nq, n, na = rigid.n_q, rigid.n_drones, len(rigid.attitude_coordinates)
    assert f.m.shape == (nq, nq) and f.c.shape == (nq,)
    assert f.j.shape == (6 * n, nq) and f.j_v.shape == (3 * n, nq) and f.j_w.shape == (3 * n, nq)
    assert f.a_m.shape == (na, 3 * n) and f.psi.shape == (na, nq)
    np.testing.assert_array_equal(f.psi, rigid.psi)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_mass_matrix_spd_and_energy(rigid, seed):
    q, qd = sample_state(rigid, seed)
    f = rigid.full_model(q, qd)
    np.testing.assert_allclose(f.m, f.m.T, atol=1e-12)
    assert np.linalg.eigvalsh(f.m).min() > 0
    t, _ = energies(rigid, q, qd)
    assert 0.5 * qd @ f.m @ qd == pytest.approx(t, rel=1e-7)


@pytest.mark.parametrize("seed", [0, 1])
def test_gravity_is_potential_gradient(rigid, seed):
    q, _ = sample_state(rigid, seed)
    c = rigid.full_model(q, np.zeros(rigid.n_q)).c
    zero = np.zeros(rigid.n_q)
    grad = []
    for k in range(rigid.n_q):
        e = np.zeros(rigid.n_q)
        e[k] = H
        grad.append((energies(rigid, q + e, zero)[1] - energies(rigid, q - e, zero)[1]) / (2 * H))
    np.testing.assert_allclose(c, grad, atol=1e-6)


@pytest.mark.parametrize("seed", [0, 1])
def test_rotor_jacobians_fd(rigid, seed):
    """J rows: twists [v(D_i); ω_i] of the rotor frames, expressed in F_d."""
    q, qd = sample_state(rigid, seed)
    f = rigid.full_model(q, qd)
    k = rigid.kinematics(q)
    kp, km = rigid.kinematics(q + H * qd), rigid.kinematics(q - H * qd)
    v = (kp.rotor_origins - km.rotor_origins) / (2 * H)
    rdot = (kp.rotor_rotations - km.rotor_rotations) / (2 * H)
    twist = f.j @ qd
    for i in range(rigid.n_drones):
        rd = k.rotor_rotations[i]
        w = vee(rdot[i] @ rd.T)
        np.testing.assert_allclose(twist[6 * i : 6 * i + 3], rd.T @ v[i], atol=1e-7)
        np.testing.assert_allclose(twist[6 * i + 3 : 6 * i + 6], rd.T @ w, atol=1e-7)
        np.testing.assert_array_equal(f.j_v[3 * i : 3 * i + 3], f.j[6 * i : 6 * i + 3])
        np.testing.assert_array_equal(f.j_w[3 * i : 3 * i + 3], f.j[6 * i + 3 : 6 * i + 6])


def test_attitude_map(rigid):
    q, qd = sample_state(rigid, seed=4)
    f = rigid.full_model(q, qd)
    np.testing.assert_allclose(f.a_m, f.psi @ np.linalg.solve(f.m, f.j_w.T), atol=1e-9)


def test_spherical_robot_raises(three):
    with pytest.raises(fpr.ModelError, match="spherical"):
        three.full_model(Q3, np.zeros(9))
    with pytest.raises(fpr.ModelError, match="spherical"):
        three.full_model_batch(np.tile(Q3, (3, 1)), np.zeros((3, 9)))
    # Refused before shapes are even looked at.
    with pytest.raises(fpr.ModelError):
        three.full_model([0.0], [0.0])
