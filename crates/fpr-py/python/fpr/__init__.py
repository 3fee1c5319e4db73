"""fpr — models of flying parallel robots.

Several quadrotors attached through passive joints to an articulated mechanism
(D. Six, *Conception et commande de robots parallèles volants*, ECN 2018; equation
numbers such as E2.17 are the thesis's). The numerics are the Rust crate ``fpr-core``;
this package exposes them on numpy ``float64`` arrays.

>>> import fpr, numpy as np
>>> robot = fpr.Robot.load("robots/three_drones.toml")        # doctest: +SKIP
>>> dyn = robot.dynamics(np.zeros(robot.n_q), np.zeros(robot.n_q))  # doctest: +SKIP
>>> dyn.m_t.shape                                               # doctest: +SKIP
(9, 9)

Conventions: SI units, radians, world frame ``z`` up, gravity ``[0, 0, -g]``; arrays
are C-ordered, matrices indexed ``[row, column]``; batched methods (``*_batch``) add a
leading axis of length ``N`` to every input and output.

Controllers, simulation, logs: :class:`Controller` (the thesis's cascade and
two-drone controllers, gains from the robot file), :func:`simulate` (a closed-loop
flight of the simulator, returning a :class:`Run` of numpy arrays with its T4.6
error table and plots), :func:`read_mcap` (an MCAP log back as numpy arrays),
:class:`Plant` / :class:`PlantBatch` (fpr-sim's rapier3d plant stepped from Python, one
or ``N`` at a time, the GIL released; :mod:`fpr.gym`: Gymnasium environments on it),
:func:`campaign` (a Monte Carlo campaign of dispersed flights to a Parquet table, the
runs of ``fpr campaign`` through :class:`CampaignRunner`; needs pyarrow).

Flying through shared memory: :mod:`fpr.messages` (numpy dtypes of every message of
``fpr_daemon::messages``, the enums of modes, requests, failsafes) and :mod:`fpr.daemon`
(:class:`fpr.daemon.Client`, a pilot of ``fpr-daemon`` over iceoryx2).

Errors: every exception raised by fpr derives from :class:`FprError`
(:class:`LoadError`, :class:`DimensionError`, :class:`ModelError`, :class:`GeometryError`,
:class:`ParameterError`, :class:`ScenarioError`, :class:`LogError`, :class:`DaemonError`,
:class:`DaemonTimeout`).
"""

from ._fpr import (
    CampaignRunner,
    Controller,
    DaemonClient,
    DaemonError,
    DaemonTimeout,
    DimensionError,
    Drone,
    Dynamics,
    FprError,
    FullModel,
    GeometricSolution,
    GeometryError,
    Identification,
    IdentificationError,
    Kinematics,
    LoadError,
    LogError,
    McapLog,
    ModelError,
    ParameterError,
    Plant,
    PlantBatch,
    Robot,
    Run,
    ScenarioError,
    Singularity,
    Status,
    WholeIdentification,
    WrenchObserver,
    __version__,
    identify,
    identify_whole,
    read_mcap,
    simulate,
)

from . import daemon, messages  # noqa: E402  (after the extension: they use it)
from ._campaign import campaign  # noqa: E402

__all__ = [
    "CampaignRunner",
    "Controller",
    "DaemonClient",
    "DaemonError",
    "DaemonTimeout",
    "DimensionError",
    "Drone",
    "Dynamics",
    "FprError",
    "FullModel",
    "GeometricSolution",
    "GeometryError",
    "Identification",
    "IdentificationError",
    "Kinematics",
    "LoadError",
    "LogError",
    "McapLog",
    "ModelError",
    "ParameterError",
    "Plant",
    "PlantBatch",
    "Robot",
    "Run",
    "ScenarioError",
    "Singularity",
    "Status",
    "WholeIdentification",
    "WrenchObserver",
    "__version__",
    "campaign",
    "identify",
    "identify_whole",
    "read_mcap",
    "simulate",
]
