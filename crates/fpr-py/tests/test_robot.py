"""Robot loading, properties, repr, pickling."""

import pickle

import numpy as np
import pytest

import fpr
from conftest import robot_path


def test_package_exports():
    for name in fpr.__all__:
        assert hasattr(fpr, name)
    assert isinstance(fpr.__version__, str)
    assert fpr.Robot.__module__ == "fpr._fpr"
    assert fpr.FprError.__module__ == "fpr"


def test_three_drones_properties(three):
    assert three.name == "three_drones"
    assert three.coordinates == ["x", "y", "z", "phi", "theta", "psi", "q1", "q2", "q3"]
    assert three.n_q == 9 and three.n_p == 9 and three.n_drones == 3 and three.n_spherical == 3
    assert three.passive_coordinates == three.coordinates
    assert three.passive_indices == list(range(9))
    assert three.drone_names == ["D1", "D2", "D3"]
    assert three.drone_attachments == ["spherical"] * 3
    assert three.force_axes == ["x", "y", "z"]
    np.testing.assert_allclose(three.drone_masses, [1.5, 1.5, 1.5])
    np.testing.assert_allclose(three.gravity, [0.0, 0.0, -9.81])
    assert three.path == robot_path("three_drones")
    assert three.n_bodies == len(three.body_names) == len(three.body_parents)
    assert three.body_parents[0] is None
    assert all(p is None or p < k for k, p in enumerate(three.body_parents))
    assert set(three.body_parts) == {"passive"}
    assert three.psi.shape == (0, 9)


def test_two_drones_properties(two):
    assert two.coordinates == ["y", "x", "z", "psi", "theta", "phi", "q2", "q3", "phi1", "q4"]
    assert two.passive_coordinates == ["y", "z", "phi", "q2"]
    assert two.passive_indices == [0, 2, 5, 6]
    assert two.force_axes == ["y", "z"]
    assert two.drone_attachments == ["rigid", "rigid"]
    assert two.n_spherical == 0
    assert two.attitude_coordinates == ["theta1", "phi1", "phi2", "theta2", "psi"]
    assert two.psi.shape == (5, 10)
    parts = dict(zip(two.body_names, two.body_parts))
    assert parts["B1"] == "passive" and parts["D1"] == "drone"
    # A rigid drone's mass is its chain's mass.
    masses = dict(zip(two.body_names, two.body_masses))
    np.testing.assert_allclose(two.drone_masses[1], masses["D2"] + masses["D2p"])
    np.testing.assert_allclose(two.drone_masses[0], masses["D1"])


def test_body_arrays(any_robot):
    nb = any_robot.n_bodies
    assert any_robot.body_masses.shape == (nb,)
    assert any_robot.body_coms.shape == (nb, 3)
    inertias = any_robot.body_inertias
    assert inertias.shape == (nb, 3, 3)
    np.testing.assert_allclose(inertias, np.swapaxes(inertias, 1, 2))
    for m, i in zip(any_robot.body_masses, inertias):
        if m > 0:
            assert np.all(np.linalg.eigvalsh(i) > 0)
        else:
            assert not i.any()


def test_drones(any_robot):
    drones = any_robot.drones
    assert [d.name for d in drones] == any_robot.drone_names
    for i, d in enumerate(drones):
        assert d.index == i
        assert d.attachment == any_robot.drone_attachments[i]
        assert d.mass == any_robot.drone_masses[i]
        assert d.joint_body in any_robot.body_names
        assert d.joint_point.shape == (3,)
        assert d.rotor_positions.shape == (4, 3)
        assert d.allocation.shape == (6, 4) and d.allocation_inverse.shape == (4, 4)
        np.testing.assert_allclose(d.allocation_inverse @ d.allocation[2:], np.eye(4), atol=1e-9)
        assert len(d.spin) == 4 and sum(d.spin) == 0
        assert 0 <= d.speed_min < d.speed_max and d.k_t > 0 and d.k_d > 0 and d.arm > 0
        if d.attachment == "spherical":
            assert d.inertia.shape == (3, 3)
        else:
            assert d.inertia is None
        assert repr(d).startswith("Drone(name='")


def test_repr(three):
    assert repr(three) == "Robot(name='three_drones', n_q=9, n_p=9, drones=['D1', 'D2', 'D3'])"


def test_loads_and_pickle(three):
    text = robot_path("three_drones").read_text()
    r = fpr.Robot.loads(text)
    assert r.path is None and r.name == "three_drones"
    r2 = pickle.loads(pickle.dumps(three))
    assert r2.coordinates == three.coordinates
    q = np.linspace(-0.3, 0.3, 9)
    np.testing.assert_array_equal(r2.dynamics(q, q).m_t, three.dynamics(q, q).m_t)


def test_load_accepts_str_and_pathlike():
    p = robot_path("two_drones_prototype")
    assert fpr.Robot.load(str(p)).name == fpr.Robot.load(p).name == "two_drones_prototype"


def test_result_helpers(three):
    d = three.dynamics(np.zeros(9), np.zeros(9))
    assert fpr.Dynamics.fields == ("m_t", "c_t", "j_p", "r_r", "drone_rotations", "m_p", "c_p", "m_a", "c_a")
    dd = d.as_dict()
    assert list(dd) == list(fpr.Dynamics.fields)
    assert dd["m_t"] is d.m_t
    assert "m_t=<array (9, 9)>" in repr(d)
    with pytest.raises(AttributeError):
        d.m_t = None
