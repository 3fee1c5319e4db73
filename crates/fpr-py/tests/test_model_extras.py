"""Robot.attitude_moments (E2.18-E2.22) and Robot.joint_rates (E3.24-E3.25), against
finite differences of rotations computed with numpy."""

import numpy as np
import pytest

import fpr
from conftest import ETA3, ETA_D3, Q2, QD2, vee
from fpr.plot import _bryant

H = 1e-5


def test_attitude_moments_euler_equations(three):
    """m = I ω̇ + ω × I ω with ω = vee(Rᵀ Ṙ) from finite differences of R(η(t))."""
    etadd = np.array([0.3, -0.2, 0.1, 0.0, 0.5, -0.4, 0.2, 0.1, 0.3])
    m = three.attitude_moments(ETA3, ETA_D3, etadd)
    assert m.shape == (9,) and m.dtype == np.float64

    def eta_at(t):
        return ETA3 + ETA_D3 * t + 0.5 * etadd * t * t

    def omega(t, i):
        s = slice(3 * i, 3 * i + 3)
        r = _bryant(eta_at(t)[s])
        rdot = (_bryant(eta_at(t + H)[s]) - _bryant(eta_at(t - H)[s])) / (2 * H)
        return vee(r.T @ rdot)

    for i, drone in enumerate(three.drones):
        inertia = drone.inertia
        w = omega(0.0, i)
        wdot = (omega(H, i) - omega(-H, i)) / (2 * H)
        expected = inertia @ wdot + np.cross(w, inertia @ w)
        np.testing.assert_allclose(m[3 * i : 3 * i + 3], expected, rtol=1e-5, atol=1e-9)


def test_attitude_moments_batch_and_errors(three, two):
    e = np.stack([ETA3, 0.5 * ETA3])
    mb = three.attitude_moments(e, np.stack([ETA_D3, ETA_D3]), np.zeros((2, 9)))
    assert mb.shape == (2, 9)
    np.testing.assert_array_equal(mb[1], three.attitude_moments(e[1], ETA_D3, np.zeros(9)))
    # At rest: no moment (gravity acts at the centre of mass).
    np.testing.assert_allclose(three.attitude_moments(ETA3, np.zeros(9), np.zeros(9)), 0.0, atol=1e-15)
    with pytest.raises(fpr.DimensionError):
        three.attitude_moments(ETA3, ETA_D3, np.zeros(8))
    assert two.attitude_moments(np.zeros(0), np.zeros(0), np.zeros(0)).shape == (0,)


def twists_by_differences(robot, q, qd):
    """[v(D_i); ω_i] of each rotor frame, in that frame, from the kinematics at q ± h q̇."""
    kp, km, k0 = robot.kinematics(q + H * qd), robot.kinematics(q - H * qd), robot.kinematics(q)
    out = []
    for i in range(robot.n_drones):
        r = k0.rotor_rotations[i]
        v = r.T @ (kp.rotor_origins[i] - km.rotor_origins[i]) / (2 * H)
        w = vee(r.T @ (kp.rotor_rotations[i] - km.rotor_rotations[i]) / (2 * H))
        out.extend([v, w])
    return np.concatenate(out)


def test_joint_rates_recover_qd(two, proto):
    for robot in (two, proto):
        q = Q2[: robot.n_q]
        qd = QD2[: robot.n_q]
        t = twists_by_differences(robot, q, qd)
        np.testing.assert_allclose(robot.joint_rates(q, t), qd, rtol=1e-6, atol=1e-7)
        # Through the full model's Jacobian too.
        j = robot.full_model(q, qd).j
        np.testing.assert_allclose(robot.joint_rates(q, j @ qd), qd, atol=1e-10)
    qb = np.stack([Q2, Q2 + 0.01])
    tb = np.stack([twists_by_differences(two, qb[0], QD2), twists_by_differences(two, qb[1], QD2)])
    out = two.joint_rates(qb, tb)
    assert out.shape == (2, 10)
    np.testing.assert_allclose(out, np.stack([QD2, QD2]), rtol=1e-6, atol=1e-7)


def test_joint_rates_errors(three, two):
    with pytest.raises(fpr.ModelError, match="spherical"):
        three.joint_rates(np.zeros(9), np.zeros(18))
    with pytest.raises(fpr.DimensionError) as e:
        two.joint_rates(Q2, np.zeros(11))
    assert e.value.argument == "twists"
    with pytest.raises(fpr.DimensionError):
        two.joint_rates(np.stack([Q2, Q2]), np.zeros((3, 12)))
