"""Every error path raises an exception of the fpr hierarchy with the Rust message."""

import numpy as np
import pytest

import fpr
from conftest import Q2, Q3, robot_path

TEXT = robot_path("three_drones").read_text()


def test_hierarchy():
    for cls in (fpr.LoadError, fpr.DimensionError, fpr.ModelError, fpr.GeometryError):
        assert issubclass(cls, fpr.FprError)
    assert issubclass(fpr.FprError, Exception)
    assert issubclass(fpr.DimensionError, ValueError)
    assert issubclass(fpr.GeometryError, ValueError)
    assert not issubclass(fpr.LoadError, ValueError)
    assert fpr.LoadError.__doc__


def test_missing_file(tmp_path):
    p = tmp_path / "nope.toml"
    with pytest.raises(fpr.LoadError, match="cannot read") as e:
        fpr.Robot.load(p)
    assert e.value.file == str(p) and e.value.field is None and str(p) in str(e.value)


def test_directory(tmp_path):
    with pytest.raises(fpr.LoadError, match="cannot read"):
        fpr.Robot.load(tmp_path)


def test_invalid_toml(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text("name = \n")
    with pytest.raises(fpr.LoadError, match="invalid TOML") as e:
        fpr.Robot.load(p)
    assert e.value.file == str(p)


def test_unknown_key(tmp_path):
    p = tmp_path / "robot.toml"
    p.write_text(TEXT.replace('name = "B1"', 'name = "B1"\ncolour = "red"', 1))
    with pytest.raises(fpr.LoadError) as e:
        fpr.Robot.load(p)
    msg = str(e.value)
    assert str(p) in msg and "body.B1.colour" in msg and "unknown key" in msg
    assert e.value.file == str(p) and e.value.field == "body.B1.colour"


def test_unknown_top_level_key():
    with pytest.raises(fpr.LoadError, match="`wings`") as e:
        fpr.Robot.loads("wings = 4\n" + TEXT, file="inline.toml")
    assert e.value.file == "inline.toml" and e.value.field == "wings"


def test_wrong_type():
    with pytest.raises(fpr.LoadError, match="expected a number") as e:
        fpr.Robot.loads(TEXT.replace("gravity = 9.81", 'gravity = "lots"', 1))
    assert e.value.field == "gravity" and e.value.value == '"lots"'


def test_invalid_model_value():
    """Well-formed but refused by the model validation: file, field and value in the message."""
    bad = TEXT.replace("mass = 1.5", "mass = -1.5", 1)
    assert bad != TEXT
    with pytest.raises(fpr.LoadError) as e:
        fpr.Robot.loads(bad, file="neg.toml")
    assert e.value.file == "neg.toml"
    assert e.value.field and "mass" in e.value.field and e.value.value == "-1.5"
    assert "neg.toml" in str(e.value) and "-1.5" in str(e.value)


def test_unknown_coordinate():
    with pytest.raises(fpr.LoadError, match="q1") as e:
        fpr.Robot.loads(TEXT.replace('"q1"', '"q7"', 1))
    assert e.value.field is not None


@pytest.mark.parametrize(
    "call",
    [
        lambda r: r.kinematics(Q3[:8]),
        lambda r: r.kinematics(Q3, Q3[:3]),
        lambda r: r.kinematics(np.zeros((1, 9))),
        lambda r: r.kinematics(1.0),
        lambda r: r.dynamics(Q3[:8], Q3),
        lambda r: r.dynamics(Q3, np.zeros(10)),
        lambda r: r.dynamics(Q3, Q3, np.zeros(8)),
        lambda r: r.dynamics(Q3, Q3, None, np.zeros(3)),
        lambda r: r.dynamics([], []),
        lambda r: r.singularity(Q3[:2]),
        lambda r: r.kinematics_batch(Q3),
        lambda r: r.dynamics_batch(np.zeros((2, 9)), np.zeros((2, 8))),
    ],
)
def test_dimension_errors(three, call):
    with pytest.raises(fpr.DimensionError) as e:
        call(three)
    err = e.value
    assert err.argument in str(err) and isinstance(err.expected, tuple) and isinstance(err.got, tuple)
    assert "the robot expects" in str(err)


def test_dimension_error_attributes(three, two):
    with pytest.raises(fpr.DimensionError) as e:
        three.dynamics(Q3, np.zeros(7))
    assert (e.value.argument, e.value.expected, e.value.got) == ("qd", (9,), (7,))
    with pytest.raises(fpr.DimensionError) as e:
        two.full_model_batch(np.zeros((3, 10)), np.zeros((3, 9)))
    assert (e.value.argument, e.value.expected, e.value.got) == ("qd", (3, 10), (3, 9))
    with pytest.raises(fpr.DimensionError) as e:
        two.full_model(Q2[:9], Q2)
    assert e.value.argument == "q"
    # Spherical drones: eta is 3 per drone; the two-drone robots take none.
    with pytest.raises(fpr.DimensionError, match="eta"):
        two.dynamics(Q2, Q2, [0.0, 0.0, 0.0])


def test_not_numbers(three):
    with pytest.raises((TypeError, ValueError)):
        three.dynamics(["a"] * 9, Q3)
    with pytest.raises((TypeError, ValueError)):
        three.kinematics(None)
    with pytest.raises((TypeError, ValueError)):
        three.kinematics([[0.0, 1.0], [2.0]])  # ragged


def test_non_finite_inputs_do_not_crash(three, two):
    q = Q3.copy()
    q[3] = np.nan
    d = three.dynamics(q, np.zeros(9))
    assert np.isnan(d.m_t).any()
    k = three.kinematics(np.full(9, np.inf))
    assert not np.isfinite(k.positions).all()
    three.singularity(q)
    q2 = Q2.copy()
    q2[5] = np.nan
    with pytest.raises(fpr.ModelError, match="positive definite"):
        two.full_model(q2, np.zeros(10))
    with pytest.raises(fpr.ModelError, match="batch row 1"):
        two.full_model_batch(np.array([Q2, q2]), np.zeros((2, 10)))


def test_exceptions_catchable_as_fpr_error(three):
    with pytest.raises(fpr.FprError):
        three.full_model(Q3, Q3)
    with pytest.raises(fpr.FprError):
        fpr.Robot.loads("")
    with pytest.raises(fpr.FprError):
        three.dynamics(Q3, Q3[:1])
