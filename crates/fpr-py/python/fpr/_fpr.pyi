"""Type stubs of the extension module ``fpr._fpr`` (pyo3).

Shape notation: ``n_q`` generalized coordinates, ``n_p`` passive coordinates, ``n`` drones,
``n_s`` spherical drones, ``n_b`` bodies, ``n_f = n * len(force_axes)`` force rows,
``n_a`` attitude coordinates, ``N`` batch size. All arrays are numpy ``float64``, C order.
Batched methods return the same classes with a leading axis ``N`` on every field
(scalars become ``(N,)`` arrays).
"""

import os
from typing import Any, Literal, final

import numpy as np
import numpy.typing as npt

__version__: str

__all__ = [
    "DimensionError",
    "Drone",
    "Dynamics",
    "FprError",
    "FullModel",
    "GeometricSolution",
    "GeometryError",
    "Kinematics",
    "LoadError",
    "ModelError",
    "Robot",
    "Singularity",
    "__version__",
]

_ArrayLike = npt.ArrayLike
_FloatArray = npt.NDArray[np.float64]
_DroneRef = int | str

class FprError(Exception):
    """Base class of every error raised by fpr."""

class LoadError(FprError):
    """A robot file could not be read, parsed or validated."""

    file: str
    field: str | None
    value: str | None

class DimensionError(FprError, ValueError):
    """An array argument has the wrong shape (``None`` in ``expected``: any length)."""

    argument: str
    expected: tuple[int | None, ...]
    got: tuple[int, ...]

class ModelError(FprError):
    """The operation is not defined for this robot or at this configuration."""

class GeometryError(FprError, ValueError):
    """No assembly of the two-drone robot reaches the given drone poses."""

    distance: float | None

class _Result:
    fields: tuple[str, ...]
    def as_dict(self) -> dict[str, Any]: ...

@final
class Kinematics(_Result):
    """Kinematics at ``q`` (and ``qd``), world frame, SI units."""

    positions: _FloatArray
    """Body-frame origins, ``(n_b, 3)``, m."""
    rotations: _FloatArray
    """Body rotations ``⁰R_k``, ``(n_b, 3, 3)`` (columns: body axes in ``F_o``)."""
    com_positions: _FloatArray
    """Body centres of mass, ``(n_b, 3)``, m (frame origin for massless bodies)."""
    joint_points: _FloatArray
    """Drone joint points ``O_i``, ``(n, 3)``, m."""
    joint_jacobians: _FloatArray
    """``J_i`` (E2.3), twist ``[v(O_i); ω]`` Jacobians, ``(n, 6, n_q)``."""
    rotor_rotations: _FloatArray
    """Rotor frames ``F_d`` of rigid drones, ``(n, 3, 3)`` (NaN for spherical drones)."""
    rotor_origins: _FloatArray
    """Rotor-frame origins ``D`` of rigid drones, ``(n, 3)``, m (NaN for spherical drones)."""
    velocities: _FloatArray | None
    """Body-origin linear velocities, ``(n_b, 3)``, m/s (None without ``qd``)."""
    angular_velocities: _FloatArray | None
    """Body angular velocities, ``(n_b, 3)``, rad/s (None without ``qd``)."""
    jdot_qdot: _FloatArray | None
    """``J̇_i q̇`` = ``[a(O_i); ω̇]`` with ``q̈ = 0``, no gravity, ``(n, 6)`` (None without ``qd``)."""

@final
class Dynamics(_Result):
    """Decoupled model: ``M_t q̈_p + c_t = J_pᵀ R_r f_z`` (E2.17, E2.25), ``M_a q̈_a + c_a = m`` (E2.22)."""

    m_t: _FloatArray
    """``M_t``, ``(n_p, n_p)``."""
    c_t: _FloatArray
    """``c_t``, ``(n_p,)``."""
    j_p: _FloatArray
    """``J_p``, ``(n_f, n_p)``."""
    r_r: _FloatArray
    """``R_r``, ``(n_f, n)``."""
    drone_rotations: _FloatArray
    """``R_i``, ``(n, 3, 3)``."""
    m_p: _FloatArray
    """``M_p`` (E2.10, passive structure alone), ``(n_p, n_p)``."""
    c_p: _FloatArray
    """``c_p`` (E2.10), ``(n_p,)``."""
    m_a: _FloatArray
    """``M_a``, ``(3 n_s, 3 n_s)``."""
    c_a: _FloatArray
    """``c_a``, ``(3 n_s,)``."""

@final
class FullModel(_Result):
    """Full model: ``M q̈ + c = J_vᵀ f + J_ωᵀ m`` (E3.40), ``A_m = Ψ M⁻¹ J_ωᵀ`` (E3.45)."""

    m: _FloatArray
    """``M``, ``(n_q, n_q)``."""
    c: _FloatArray
    """``c``, ``(n_q,)``."""
    j: _FloatArray
    """``J``: rotor-frame twists ``[v(D_i); ω_i]`` in ``F_d``, ``(6 n, n_q)``."""
    j_v: _FloatArray
    """Linear rows of ``J``, ``(3 n, n_q)``."""
    j_w: _FloatArray
    """Angular rows of ``J``, ``(3 n, n_q)``."""
    a_m: _FloatArray
    """``A_m``, ``(n_a, 3 n)``."""
    psi: _FloatArray
    """``Ψ``, ``(n_a, n_q)``."""

@final
class Singularity(_Result):
    """Singularity measures (§3.1.2)."""

    det_d: float | _FloatArray | None
    """``det D`` (E3.8–E3.9), m; None unless the robot has three spherical drones."""
    jp_singular_values: _FloatArray
    """Singular values of ``J_p``, descending, ``(n_p,)``."""
    jp_condition: float | _FloatArray
    """``σ_max / σ_min`` of ``J_p`` (inf at rank loss)."""
    jp_kernel: _FloatArray
    """Right singular vector of the smallest singular value, ``(n_p,)``."""

@final
class GeometricSolution(_Result):
    """Two-drone direct geometric model (E3.18–E3.22)."""

    q: _FloatArray
    """Configuration in the robot's coordinate order, ``(n_q,)``."""
    q_thesis: _FloatArray
    """``[y, x, z, ψ, θ, φ, q_2, q_3, φ_1]``, ``(9,)``."""
    pivot: float
    """Extra-pivot angle ``q_4`` of drone 2, rad."""

@final
class Drone:
    """One drone: attachment, mass, rotors (E1.3–E1.5)."""

    name: str
    index: int
    attachment: Literal["spherical", "rigid"]
    mass: float
    """kg (whole drone chain for rigid drones)."""
    joint_body: str
    joint_point: _FloatArray
    """``O_i`` in the frame of ``joint_body``, ``(3,)``, m."""
    inertia: _FloatArray | None
    """Spherical drones: inertia at the centre of mass in ``F_i``, ``(3, 3)``, kg·m² (None for rigid)."""
    k_t: float
    """Thrust constant, N·s²."""
    k_d: float
    """Drag-moment constant, N·m·s²."""
    arm: float
    """Distance between adjacent rotors, m."""
    spin: tuple[int, int, int, int]
    speed_min: float
    """rad/s."""
    speed_max: float
    """rad/s."""
    rotor_positions: _FloatArray
    """Rotor positions in ``F_d``, ``(4, 3)``, m."""
    allocation: _FloatArray
    """``Q`` (E1.4), ``(6, 4)``: ``[f; m] = Q Ω``."""
    allocation_inverse: _FloatArray
    """``Q_r⁻¹`` (E1.5), ``(4, 4)``: ``Ω = Q_r⁻¹ [f_z; m]``."""

@final
class Robot:
    """A flying parallel robot loaded from a robot description file."""

    @staticmethod
    def load(path: str | os.PathLike[str]) -> Robot:
        """Loads and validates a robot file (raises :class:`LoadError`)."""
    @staticmethod
    def loads(text: str, file: str | None = None) -> Robot:
        """Builds a robot from a robot file's text; ``file`` names it in errors (default ``"<string>"``)."""
    @property
    def name(self) -> str: ...
    @property
    def path(self) -> os.PathLike[str] | None: ...
    @property
    def coordinates(self) -> list[str]:
        """Names of the generalized coordinates, in the order of ``q``."""
    @property
    def n_q(self) -> int: ...
    @property
    def n_p(self) -> int: ...
    @property
    def n_drones(self) -> int: ...
    @property
    def n_spherical(self) -> int: ...
    @property
    def n_bodies(self) -> int: ...
    @property
    def passive_coordinates(self) -> list[str]: ...
    @property
    def passive_indices(self) -> list[int]:
        """``q_p = q[robot.passive_indices]``."""
    @property
    def force_axes(self) -> list[Literal["x", "y", "z"]]: ...
    @property
    def attitude_coordinates(self) -> list[str]: ...
    @property
    def psi(self) -> _FloatArray:
        """``Ψ`` (E3.44), ``(n_a, n_q)``."""
    @property
    def gravity(self) -> _FloatArray:
        """``[0, 0, -g]``, m/s², ``(3,)``."""
    @property
    def body_names(self) -> list[str]: ...
    @property
    def body_parents(self) -> list[int | None]: ...
    @property
    def body_parts(self) -> list[Literal["passive", "drone"]]: ...
    @property
    def body_masses(self) -> _FloatArray:
        """``(n_b,)``, kg."""
    @property
    def body_coms(self) -> _FloatArray:
        """Centres of mass in the body frames, ``(n_b, 3)``, m."""
    @property
    def body_inertias(self) -> _FloatArray:
        """Inertias about the centres of mass, body axes, ``(n_b, 3, 3)``, kg·m²."""
    @property
    def drone_names(self) -> list[str]: ...
    @property
    def drone_masses(self) -> _FloatArray:
        """``(n,)``, kg."""
    @property
    def drone_attachments(self) -> list[Literal["spherical", "rigid"]]: ...
    @property
    def drones(self) -> list[Drone]: ...
    def kinematics(self, q: _ArrayLike, qd: _ArrayLike | None = None) -> Kinematics:
        """Kinematics at ``q`` ``(n_q,)`` and optional ``qd`` ``(n_q,)``."""
    def kinematics_batch(self, q: _ArrayLike, qd: _ArrayLike | None = None) -> Kinematics:
        """Batched :meth:`kinematics`: ``q``, ``qd`` ``(N, n_q)``; releases the GIL."""
    def dynamics(
        self,
        q: _ArrayLike,
        qd: _ArrayLike,
        eta: _ArrayLike | None = None,
        eta_dot: _ArrayLike | None = None,
    ) -> Dynamics:
        """Decoupled model; ``eta``, ``eta_dot`` ``(3 n_s,)`` Bryant angles/rates (default 0)."""
    def dynamics_batch(
        self,
        q: _ArrayLike,
        qd: _ArrayLike,
        eta: _ArrayLike | None = None,
        eta_dot: _ArrayLike | None = None,
    ) -> Dynamics:
        """Batched :meth:`dynamics`: ``(N, n_q)`` and ``(N, 3 n_s)`` inputs; releases the GIL."""
    def full_model(self, q: _ArrayLike, qd: _ArrayLike) -> FullModel:
        """Full model (raises :class:`ModelError` for robots with spherical drones)."""
    def full_model_batch(self, q: _ArrayLike, qd: _ArrayLike) -> FullModel:
        """Batched :meth:`full_model`; releases the GIL."""
    def singularity(self, q: _ArrayLike) -> Singularity:
        """``det D`` (three-legged platform) and singular values of ``J_p`` at ``q``."""
    def singularity_batch(self, q: _ArrayLike) -> Singularity:
        """Batched :meth:`singularity`; releases the GIL."""
    def omega_squared(self, drone: _DroneRef, thrust: _ArrayLike, moments: _ArrayLike) -> _FloatArray:
        """``Ω = Q_r⁻¹ [f_z; m]``: float + ``(3,)`` → ``(4,)``; ``(N,)`` + ``(N, 3)`` → ``(N, 4)``."""
    def wrench(self, drone: _DroneRef, omega_squared: _ArrayLike) -> _FloatArray:
        """``[f; m] = Q Ω``: ``(4,)`` → ``(6,)``; ``(N, 4)`` → ``(N, 6)``."""
    def geometric_model(
        self,
        rotor_rotations: _ArrayLike,
        rotor_origins: _ArrayLike,
        mode: Literal["positive", "negative"] = "positive",
    ) -> GeometricSolution:
        """Two-drone geometric model from rotor frames ``(2, 3, 3)`` and origins ``(2, 3)``."""
    def __reduce__(self) -> tuple[Any, tuple[str, str]]: ...

