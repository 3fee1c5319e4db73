"""Batched calls equal looped single calls, have stacked shapes, and release the GIL."""

import threading
import time

import numpy as np
import pytest

import fpr
from conftest import sample_state

N = 5


def stack(robot, seed=0, n=N):
    qs, qds = zip(*(sample_state(robot, seed + i) for i in range(n)))
    return np.array(qs), np.array(qds)


def assert_same(batched, singles):
    for f in type(batched).fields:
        b = getattr(batched, f)
        s = [getattr(x, f) for x in singles]
        if b is None:
            assert all(v is None for v in s)
            continue
        b = np.asarray(b)
        assert b.shape == (len(singles), *np.shape(s[0])), f
        np.testing.assert_array_equal(b, np.array(s), err_msg=f)


@pytest.mark.parametrize("with_qd", [False, True])
def test_kinematics_batch(any_robot, with_qd):
    q, qd = stack(any_robot)
    if with_qd:
        assert_same(any_robot.kinematics_batch(q, qd), [any_robot.kinematics(a, b) for a, b in zip(q, qd)])
    else:
        assert_same(any_robot.kinematics_batch(q), [any_robot.kinematics(a) for a in q])


def test_dynamics_batch(any_robot):
    q, qd = stack(any_robot)
    ns3 = 3 * any_robot.n_spherical
    rng = np.random.default_rng(2)
    eta, eta_d = rng.uniform(-0.3, 0.3, (N, ns3)), rng.uniform(-1, 1, (N, ns3))
    batched = any_robot.dynamics_batch(q, qd, eta, eta_d)
    assert_same(batched, [any_robot.dynamics(*args) for args in zip(q, qd, eta, eta_d)])
    # Default attitudes are zeros, as in single calls.
    assert_same(any_robot.dynamics_batch(q, qd), [any_robot.dynamics(a, b) for a, b in zip(q, qd)])


@pytest.mark.parametrize("name", ["two", "proto"])
def test_full_model_batch(request, name):
    r = request.getfixturevalue(name)
    q, qd = stack(r)
    assert_same(r.full_model_batch(q, qd), [r.full_model(a, b) for a, b in zip(q, qd)])


def test_singularity_batch(any_robot):
    q, _ = stack(any_robot)
    b = any_robot.singularity_batch(q)
    s = [any_robot.singularity(x) for x in q]
    assert b.jp_condition.shape == (N,)
    if s[0].det_d is None:
        assert b.det_d is None
    else:
        np.testing.assert_array_equal(b.det_d, [x.det_d for x in s])
    np.testing.assert_array_equal(b.jp_condition, [x.jp_condition for x in s])
    np.testing.assert_array_equal(b.jp_singular_values, [x.jp_singular_values for x in s])
    np.testing.assert_array_equal(b.jp_kernel, [x.jp_kernel for x in s])


def test_empty_batch(three):
    d = three.dynamics_batch(np.zeros((0, 9)), np.zeros((0, 9)))
    assert d.m_t.shape == (0, 9, 9) and d.c_a.shape == (0, 9)
    k = three.kinematics_batch(np.zeros((0, 9)))
    assert k.joint_jacobians.shape == (0, 3, 6, 9)


def test_batch_accepts_lists_and_views(three):
    q, qd = stack(three)
    a = three.dynamics_batch(q.tolist(), qd.tolist())
    b = three.dynamics_batch(np.asfortranarray(q), qd[:, :])
    big = np.zeros((N, 18))
    big[:, ::2] = q
    c = three.dynamics_batch(big[:, ::2], qd)
    for f in fpr.Dynamics.fields:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
        np.testing.assert_array_equal(getattr(a, f), getattr(c, f))


def test_batch_shape_errors(three, two):
    q, qd = stack(three)
    with pytest.raises(fpr.DimensionError, match=r"\(5, 8\).*\(N, 9\)"):
        three.dynamics_batch(q[:, :8], qd)
    with pytest.raises(fpr.DimensionError, match=r"`qd`.*\(4, 9\).*\(5, 9\)"):
        three.dynamics_batch(q, qd[:4])
    with pytest.raises(fpr.DimensionError):
        three.dynamics_batch(q[0], qd[0])
    with pytest.raises(fpr.DimensionError, match="eta"):
        three.dynamics_batch(q, qd, np.zeros((N, 8)))
    with pytest.raises(fpr.DimensionError, match="eta_dot"):
        three.dynamics_batch(q, qd, None, np.zeros((N + 1, 9)))
    with pytest.raises(fpr.DimensionError):
        three.kinematics_batch(q, qd[:, :3])
    with pytest.raises(fpr.DimensionError):
        three.singularity_batch(q.ravel())
    q2, qd2 = stack(two)
    with pytest.raises(fpr.DimensionError):
        two.full_model_batch(q2, qd2[:2])


def test_batch_releases_the_gil(three):
    """Python code runs in another thread while a batch computes."""
    n = 1
    q = np.tile(sample_state(three)[0], (n, 1))
    # Size the batch to last about 0.3 s on this machine.
    t0 = time.perf_counter()
    three.singularity_batch(np.tile(q, (2000, 1)))
    per_row = (time.perf_counter() - t0) / 2000
    rows = int(min(max(0.3 / per_row, 2000), 2_000_000))
    big = np.tile(q, (rows, 1))
    started = threading.Event()
    done = {}

    def worker():
        started.set()
        three.singularity_batch(big)
        done["end"] = time.perf_counter()

    t = threading.Thread(target=worker)
    t.start()
    started.wait()
    time.sleep(0.05)
    ran_at = time.perf_counter()  # reached only when the worker does not hold the GIL
    t.join()
    assert ran_at < done["end"]
