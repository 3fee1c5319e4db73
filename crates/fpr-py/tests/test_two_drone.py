"""Two-drone direct geometric model (E3.18–E3.22): round trips through the kinematics."""

import numpy as np
import pytest

import fpr
from conftest import Q2


@pytest.fixture(params=["two", "proto"])
def rigid(request):
    return request.getfixturevalue(request.param)


def frames(robot, q):
    k = robot.kinematics(q)
    return k.rotor_rotations, k.rotor_origins


@pytest.mark.parametrize("q2", [1.2, 0.4, -0.7, -2.0])
def test_round_trip(rigid, q2):
    q = Q2.copy()
    q[6] = q2
    mode = "positive" if q2 > 0 else "negative"
    s = rigid.geometric_model(*frames(rigid, q), mode=mode)
    assert s.q.shape == (10,) and s.q_thesis.shape == (9,)
    np.testing.assert_allclose(s.q, q, atol=1e-10)
    np.testing.assert_allclose(s.q_thesis, q[:9], atol=1e-10)
    assert s.pivot == pytest.approx(q[9], abs=1e-12)


def test_other_assembly_mode(rigid):
    """The other mode is another configuration with the same drone poses."""
    r, o = frames(rigid, Q2)
    s = rigid.geometric_model(r, o, mode="negative")
    assert s.q[6] < 0
    r2, o2 = frames(rigid, s.q)
    np.testing.assert_allclose(r2, r, atol=1e-10)
    np.testing.assert_allclose(o2, o, atol=1e-10)


def test_default_mode_is_positive(rigid):
    r, o = frames(rigid, Q2)
    np.testing.assert_array_equal(rigid.geometric_model(r, o).q, rigid.geometric_model(r, o, "positive").q)


def test_unreachable(rigid):
    r, o = frames(rigid, Q2)
    o = o.copy()
    o[1] += [0.0, 5.0, 0.0]
    with pytest.raises(fpr.GeometryError) as e:
        rigid.geometric_model(r, o)
    assert e.value.distance > 5.0
    assert isinstance(e.value, ValueError)


def test_non_finite(rigid):
    r, o = frames(rigid, Q2)
    o = o.copy()
    o[0, 0] = np.nan
    with pytest.raises(fpr.GeometryError, match="not finite") as e:
        rigid.geometric_model(r, o)
    assert e.value.distance is None


def test_errors(rigid, three):
    r, o = frames(rigid, Q2)
    with pytest.raises(ValueError, match="assembly mode"):
        rigid.geometric_model(r, o, mode="up")
    with pytest.raises(fpr.DimensionError):
        rigid.geometric_model(r[:1], o)
    with pytest.raises(fpr.DimensionError):
        rigid.geometric_model(r, o.ravel())
    with pytest.raises(fpr.ModelError, match="not a two-drone robot"):
        three.geometric_model(r, o)
