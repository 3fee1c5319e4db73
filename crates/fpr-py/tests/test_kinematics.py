"""Kinematics against finite differences of the exposed positions and rotations."""

import numpy as np
import pytest

from conftest import sample_state, vee

H = 1e-6


def fd(robot, q, qd, attr):
    """Central difference of kinematics field `attr` along qd."""
    a = getattr(robot.kinematics(q + H * qd), attr)
    b = getattr(robot.kinematics(q - H * qd), attr)
    return (a - b) / (2 * H)


def test_shapes(any_robot):
    r = any_robot
    q, qd = sample_state(r)
    k = r.kinematics(q)
    nb, n, nq = r.n_bodies, r.n_drones, r.n_q
    assert k.positions.shape == (nb, 3)
    assert k.rotations.shape == (nb, 3, 3)
    assert k.com_positions.shape == (nb, 3)
    assert k.joint_points.shape == (n, 3)
    assert k.joint_jacobians.shape == (n, 6, nq)
    assert k.rotor_rotations.shape == (n, 3, 3)
    assert k.rotor_origins.shape == (n, 3)
    assert k.velocities is None and k.angular_velocities is None and k.jdot_qdot is None
    kv = r.kinematics(q, qd)
    assert kv.velocities.shape == (nb, 3)
    assert kv.angular_velocities.shape == (nb, 3)
    assert kv.jdot_qdot.shape == (n, 6)
    for f in ("positions", "rotations", "joint_points", "joint_jacobians"):
        np.testing.assert_array_equal(getattr(k, f), getattr(kv, f))
    for f in k.fields:
        v = getattr(kv, f)
        assert v.dtype == np.float64 and v.flags.c_contiguous and v.flags.writeable


def test_rotations_orthonormal(any_robot):
    q, _ = sample_state(any_robot, seed=3)
    k = any_robot.kinematics(q)
    for r in k.rotations:
        np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)


def test_com_positions(any_robot):
    q, _ = sample_state(any_robot, seed=4)
    k = any_robot.kinematics(q)
    expected = k.positions + np.einsum("kij,kj->ki", k.rotations, any_robot.body_coms)
    np.testing.assert_allclose(k.com_positions, expected, atol=1e-14)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_joint_jacobians_fd(any_robot, seed):
    r = any_robot
    q, qd = sample_state(r, seed)
    k = r.kinematics(q, qd)
    twist = k.joint_jacobians @ qd  # (n, 6): [v(O_i); ω]
    np.testing.assert_allclose(twist[:, :3], fd(r, q, qd, "joint_points"), atol=1e-7)
    # Angular part: ω of the body carrying O_i, from Ṙ Rᵀ = [ω]×.
    rdot = fd(r, q, qd, "rotations")
    drones = r.drones
    for i, d in enumerate(drones):
        b = r.body_names.index(d.joint_body)
        w = vee(rdot[b] @ k.rotations[b].T)
        np.testing.assert_allclose(twist[i, 3:], w, atol=1e-7)


@pytest.mark.parametrize("seed", [0, 1])
def test_jdot_qdot_fd(any_robot, seed):
    r = any_robot
    q, qd = sample_state(r, seed)
    k = r.kinematics(q, qd)
    jdot = fd(r, q, qd, "joint_jacobians")
    np.testing.assert_allclose(k.jdot_qdot, jdot @ qd, atol=1e-6)


def test_body_velocities_fd(any_robot):
    r = any_robot
    q, qd = sample_state(r, seed=5)
    k = r.kinematics(q, qd)
    np.testing.assert_allclose(k.velocities, fd(r, q, qd, "positions"), atol=1e-7)
    rdot = fd(r, q, qd, "rotations")
    w = np.array([vee(rd @ rr.T) for rd, rr in zip(rdot, k.rotations)])
    np.testing.assert_allclose(k.angular_velocities, w, atol=1e-7)


def test_rotor_frames(any_robot, three):
    q, _ = sample_state(any_robot, seed=6)
    k = any_robot.kinematics(q)
    for i, att in enumerate(any_robot.drone_attachments):
        if att == "spherical":
            assert np.isnan(k.rotor_rotations[i]).all() and np.isnan(k.rotor_origins[i]).all()
        else:
            r = k.rotor_rotations[i]
            np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
            assert np.isfinite(k.rotor_origins[i]).all()


def test_accepts_sequences_and_other_dtypes(three):
    q = [0, 0, 1, 0, 0, 0, -1, -1, -1]
    a = three.kinematics(q)
    b = three.kinematics(np.array(q, dtype=np.int64))
    c = three.kinematics(tuple(float(x) for x in q))
    d = three.kinematics(np.array(q, dtype=np.float32))
    e = three.kinematics(np.repeat(np.array(q, dtype=float), 2)[::2])  # non-contiguous view
    for other in (b, c, d, e):
        np.testing.assert_array_equal(a.joint_jacobians, other.joint_jacobians)


def test_outputs_are_fresh(three):
    q = np.zeros(9)
    a = three.kinematics(q)
    a.positions[:] = 42.0
    b = three.kinematics(q)
    assert not np.any(b.positions == 42.0)
