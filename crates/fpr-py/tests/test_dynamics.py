"""Decoupled model (E2.10, E2.17, E2.22, E2.25) against independent numpy checks."""

import numpy as np
import pytest

from conftest import ETA3, ETA_D3, QD3, Q3, sample_state, vee

H = 1e-6
G = 9.81


def rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def bryant(e):
    return rx(e[0]) @ ry(e[1]) @ rz(e[2])


def passive_velocity(robot, qd):
    """qd with the non-passive coordinates frozen (the decoupled model's setting)."""
    out = np.zeros(robot.n_q)
    out[robot.passive_indices] = qd[robot.passive_indices]
    return out


def passive_energies(robot, q, qd):
    """Kinetic and potential energy of the passive bodies plus drone masses at O_i,
    from finite differences of the exposed kinematics (no model matrices)."""
    kin = robot.kinematics(q)
    kp, km = robot.kinematics(q + H * qd), robot.kinematics(q - H * qd)
    v_com = (kp.com_positions - km.com_positions) / (2 * H)
    rdot = (kp.rotations - km.rotations) / (2 * H)
    t = u = 0.0
    for b, (m, part) in enumerate(zip(robot.body_masses, robot.body_parts)):
        if m == 0 or part != "passive":
            continue
        w = vee(rdot[b] @ kin.rotations[b].T)
        inertia = kin.rotations[b] @ robot.body_inertias[b] @ kin.rotations[b].T
        t += 0.5 * m * v_com[b] @ v_com[b] + 0.5 * w @ inertia @ w
        u += m * G * kin.com_positions[b, 2]
    v_o = (kp.joint_points - km.joint_points) / (2 * H)
    for i, m in enumerate(robot.drone_masses):
        t += 0.5 * m * v_o[i] @ v_o[i]
        u += m * G * kin.joint_points[i, 2]
    return t, u


def potential(robot, q):
    return passive_energies(robot, q, np.zeros(robot.n_q))[1]


def test_shapes(any_robot):
    r = any_robot
    q, qd = sample_state(r)
    ns3 = 3 * r.n_spherical
    d = r.dynamics(q, qd, np.zeros(ns3), np.zeros(ns3))
    np_, n, nf = r.n_p, r.n_drones, r.n_drones * len(r.force_axes)
    assert d.m_t.shape == (np_, np_) and d.c_t.shape == (np_,)
    assert d.m_p.shape == (np_, np_) and d.c_p.shape == (np_,)
    assert d.j_p.shape == (nf, np_) and d.r_r.shape == (nf, n)
    assert d.drone_rotations.shape == (n, 3, 3)
    assert d.m_a.shape == (ns3, ns3) and d.c_a.shape == (ns3,)
    for f in d.fields:
        assert getattr(d, f).dtype == np.float64


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mass_matrices_spd(any_robot, seed):
    q, qd = sample_state(any_robot, seed)
    d = any_robot.dynamics(q, qd)
    for m in (d.m_t, d.m_p):
        np.testing.assert_allclose(m, m.T, atol=1e-12)
        assert np.linalg.eigvalsh(m).min() > 0
    # Adding the drones adds mass: M_t - M_p is positive semi-definite.
    assert np.linalg.eigvalsh(d.m_t - d.m_p).min() > -1e-12


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_kinetic_energy_identity(any_robot, seed):
    r = any_robot
    q, qd = sample_state(r, seed)
    qd = passive_velocity(r, qd)
    t, _ = passive_energies(r, q, qd)
    m_t = r.dynamics(q, qd).m_t
    qdp = qd[r.passive_indices]
    assert 0.5 * qdp @ m_t @ qdp == pytest.approx(t, rel=1e-7)


@pytest.mark.parametrize("seed", [0, 1])
def test_gravity_is_potential_gradient(any_robot, seed):
    r = any_robot
    q, _ = sample_state(r, seed)
    c_t = r.dynamics(q, np.zeros(r.n_q)).c_t
    grad = []
    for k in r.passive_indices:
        e = np.zeros(r.n_q)
        e[k] = H
        grad.append((potential(r, q + e) - potential(r, q - e)) / (2 * H))
    np.testing.assert_allclose(c_t, grad, atol=1e-6)


def test_lumping_sums(any_robot):
    """M_t = M_p + Σ m_i J_viᵀ J_vi and c_t = c_p + Σ m_i J_viᵀ (J̇_vi q̇ − g) (E2.15–E2.17)."""
    r = any_robot
    q, qd = sample_state(r, seed=7)
    qd = passive_velocity(r, qd)
    d = r.dynamics(q, qd)
    k = r.kinematics(q, qd)
    cols = r.passive_indices
    m_t, c_t = d.m_p.copy(), d.c_p.copy()
    for i, m in enumerate(r.drone_masses):
        jv = k.joint_jacobians[i, :3][:, cols]
        m_t += m * jv.T @ jv
        c_t += m * jv.T @ (k.jdot_qdot[i, :3] - r.gravity)
    np.testing.assert_allclose(d.m_t, m_t, atol=1e-12)
    np.testing.assert_allclose(d.c_t, c_t, atol=1e-10)


def test_coriolis_from_lagrange(three):
    """c_t(q, q̇) − c_t(q, 0) = Ṁ_t q̇ − ∂/∂q (½ q̇ᵀ M_t q̇) (Lagrange), by differences."""
    r = three
    q, qd = Q3, QD3
    ct = r.dynamics(q, qd).c_t - r.dynamics(q, np.zeros(9)).c_t
    mdot = (r.dynamics(q + H * qd, qd).m_t - r.dynamics(q - H * qd, qd).m_t) / (2 * H)
    dT = np.empty(9)
    for k in range(9):
        e = np.zeros(9)
        e[k] = H
        tp = 0.5 * qd @ r.dynamics(q + e, qd).m_t @ qd
        tm = 0.5 * qd @ r.dynamics(q - e, qd).m_t @ qd
        dT[k] = (tp - tm) / (2 * H)
    np.testing.assert_allclose(ct, mdot @ qd - dT, atol=1e-6)


def test_passive_jacobian_and_thrust_axes(any_robot):
    r = any_robot
    q, qd = sample_state(r, seed=8)
    ns3 = 3 * r.n_spherical
    eta = np.linspace(-0.2, 0.3, ns3)
    d = r.dynamics(q, qd, eta, np.zeros(ns3))
    k = r.kinematics(q)
    axes = ["xyz".index(a) for a in r.force_axes]
    na = len(axes)
    s = 0
    for i, att in enumerate(r.drone_attachments):
        rows = slice(i * na, (i + 1) * na)
        np.testing.assert_array_equal(d.j_p[rows], k.joint_jacobians[i][axes][:, r.passive_indices])
        if att == "spherical":
            np.testing.assert_allclose(d.drone_rotations[i], bryant(eta[3 * s : 3 * s + 3]), atol=1e-14)
            s += 1
        else:
            np.testing.assert_allclose(d.drone_rotations[i], k.rotor_rotations[i], atol=1e-14)
        col = d.r_r[rows]
        np.testing.assert_allclose(col[:, i], d.drone_rotations[i][axes, 2], atol=1e-14)
        others = np.delete(col, i, axis=1)
        np.testing.assert_array_equal(others, np.zeros_like(others))


def test_attitude_dynamics(three):
    """M_a = blockdiag(I T), c_a = I Ṫ η̇ + ω × I ω with ⁱω = T η̇ (E2.18–E2.22), T by differences."""
    r = three
    d = r.dynamics(Q3, QD3, ETA3, ETA_D3)
    for s, drone in enumerate(r.drones):
        e, ed = ETA3[3 * s : 3 * s + 3], ETA_D3[3 * s : 3 * s + 3]

        def t_of(eta):
            rot = bryant(eta)
            cols = []
            for j in range(3):
                dj = np.zeros(3)
                dj[j] = H
                rdot = (bryant(eta + dj) - bryant(eta - dj)) / (2 * H)
                cols.append(vee(rot.T @ rdot))  # body angular velocity per unit η̇_j
            return np.array(cols).T

        t = t_of(e)
        tdot = (t_of(e + H * ed) - t_of(e - H * ed)) / (2 * H)
        inertia = drone.inertia
        w = t @ ed
        blk = slice(3 * s, 3 * s + 3)
        np.testing.assert_allclose(d.m_a[blk, blk], inertia @ t, atol=1e-9)
        np.testing.assert_allclose(d.c_a[blk], inertia @ tdot @ ed + np.cross(w, inertia @ w), atol=1e-7)
    off = d.m_a.copy()
    for s in range(3):
        off[3 * s : 3 * s + 3, 3 * s : 3 * s + 3] = 0
    assert not off.any()


def test_eta_defaults_to_zero(three):
    a = three.dynamics(Q3, QD3)
    b = three.dynamics(Q3, QD3, np.zeros(9), np.zeros(9))
    for f in a.fields:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_two_drone_has_no_attitude_block(two):
    d = two.dynamics(*sample_state(two))
    assert d.m_a.shape == (0, 0) and d.c_a.shape == (0,)
