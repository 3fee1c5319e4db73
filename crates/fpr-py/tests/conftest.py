"""Shared fixtures: the robot files of the repository and sample configurations."""

import os
from pathlib import Path

import numpy as np
import pytest

import fpr

ROBOTS = Path(os.environ.get("FPR_ROBOTS", Path(__file__).resolve().parents[3] / "robots"))

# Configurations away from singularities (the Rust benches use the same ones).
Q3 = np.array([0.1, -0.2, 1.0, 0.05, -0.04, 0.3, -0.4, -0.5, -0.6])
QD3 = np.array([0.2, 0.1, -0.1, 0.3, -0.2, 0.1, 0.4, -0.3, 0.2])
ETA3 = np.array([0.05, -0.02, 0.1, 0.03, 0.02, -0.1, -0.04, 0.01, 0.2])
ETA_D3 = np.array([0.1, 0.2, -0.1, 0.0, 0.3, 0.1, -0.2, 0.1, 0.0])
Q2 = np.array([0.0, 0.01, 1.2, 0.02, -0.03, 0.4, 1.2, -0.3, 0.2, 0.05])
QD2 = np.array([0.1, -0.1, 0.2, 0.05, 0.02, 0.3, -0.2, 0.1, 0.1, 0.03])


def robot_path(name: str) -> Path:
    return ROBOTS / f"{name}.toml"


@pytest.fixture(scope="session")
def three() -> fpr.Robot:
    return fpr.Robot.load(robot_path("three_drones"))


@pytest.fixture(scope="session")
def two() -> fpr.Robot:
    return fpr.Robot.load(robot_path("two_drones_sim"))


@pytest.fixture(scope="session")
def proto() -> fpr.Robot:
    return fpr.Robot.load(robot_path("two_drones_prototype"))


@pytest.fixture(scope="session", params=["three_drones", "two_drones_sim", "two_drones_prototype"])
def any_robot(request) -> fpr.Robot:
    return fpr.Robot.load(robot_path(request.param))


def sample_state(robot: fpr.Robot, seed: int = 0, scale: float = 0.3):
    """A random but regular configuration and velocity for any of the robot files."""
    rng = np.random.default_rng(seed)
    base = Q3 if robot.name == "three_drones" else Q2
    q = base + scale * rng.uniform(-1, 1, robot.n_q)
    qd = rng.uniform(-1, 1, robot.n_q)
    return q, qd


def vee(s: np.ndarray) -> np.ndarray:
    """Vector of the skew-symmetric part of a 3x3 matrix."""
    return 0.5 * np.array([s[2, 1] - s[1, 2], s[0, 2] - s[2, 0], s[1, 0] - s[0, 1]])
