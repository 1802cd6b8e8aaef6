"""Rigid-body dynamics of a UR arm: pinocchio on the DH chain of ``tools.sim.kinematics``.

Link masses and centres of mass are UR's published table ("DH Parameters for calculations
of kinematics and dynamics", universal-robots.com, articles/ur/application-installation/
dh-parameters-for-calculations-of-kinematics-and-dynamics): each centre of mass is given
in the DH frame of its link (frame ``i``, at the link's distal joint), which is how this
module places it. Read from that article here: the UR3e and UR5e rows and the UR10e rows
of links 1-5. Not read here (the excerpt at hand stopped short), taken from the same
article as remembered and to be checked against it: the UR10e's link 6, the UR16e and the
CB3 models (UR3, UR5, UR10).

Inertia tensors: UR publishes none for these models (the article calls them negligible
for the UR3e and UR5e). A point mass would leave the mass matrix singular (the last link's
centre of mass sits on its own axis), so each link gets the inertia of a solid sphere of
its capsule radius (``URModel.radius_*``) about its centre of mass, plus, for the upper
arm and the forearm, a slender rod of the link's length (assumption, documented in
docs/urscript.md). The payload (``set_payload``) is a point mass at its centre of gravity
in the flange frame.

Frames: joint ``i``'s body frame is DH frame ``i-1`` turned by ``q_i`` about z (as in
``Kinematics``); DH frame ``i`` is that frame times the row's ``Tz(d) Tx(a) Rx(alpha)``.
Jacobians are of the TCP, in the base frame, linear rows first [m/s, rad/s per rad/s].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from tools.sim.kinematics import Kinematics, dh_matrix, pose_to_matrix
from tools.sim.models import URModel, get_model

#: Standard gravity [m/s^2]: the default of ``set_gravity`` is ``[0, 0, 9.82]``
#: upwards in UR's manual; the pull is the opposite of that vector.
STANDARD_GRAVITY = 9.82

#: Per model, per link 1..6: (mass [kg], centre of mass in the link's DH frame [m]).
LINK_DYNAMICS: dict[str, tuple[tuple[float, tuple[float, float, float]], ...]] = {
    "UR3e": (
        (1.98, (0.0, -0.02, 0.0)),
        (3.4445, (0.13, 0.0, 0.1157)),
        (1.437, (0.05, 0.0, 0.0238)),
        (0.871, (0.0, 0.0, 0.01)),
        (0.805, (0.0, 0.0, 0.01)),
        (0.261, (0.0, 0.0, -0.02)),
    ),
    "UR5e": (
        (3.761, (0.0, -0.02561, 0.00193)),
        (8.058, (0.2125, 0.0, 0.11336)),
        (2.846, (0.15, 0.0, 0.0265)),
        (1.37, (0.0, -0.0018, 0.01634)),
        (1.3, (0.0, 0.0018, 0.01634)),
        (0.365, (0.0, 0.0, -0.001159)),
    ),
    "UR10e": (
        (7.369, (0.021, 0.0, 0.027)),
        (13.051, (0.38, 0.0, 0.158)),
        (3.989, (0.24, 0.0, 0.068)),
        (2.1, (0.0, 0.007, 0.018)),
        (1.98, (0.0, 0.007, 0.018)),
        (0.615, (0.0, 0.0, -0.026)),  # not read here (see the module docstring)
    ),
    # Not read here (see the module docstring).
    "UR16e": (
        (7.369, (0.0, -0.016, 0.030)),
        (10.450, (0.302, 0.0, 0.160)),
        (4.321, (0.194, 0.0, 0.065)),
        (2.180, (0.0, -0.009, 0.011)),
        (2.033, (0.0, 0.018, 0.012)),
        (0.907, (0.0, 0.0, -0.044)),
    ),
    "UR3": (
        (2.0, (0.0, -0.02, 0.0)),
        (3.42, (0.13, 0.0, 0.1157)),
        (1.26, (0.05, 0.0, 0.0238)),
        (0.8, (0.0, 0.0, 0.01)),
        (0.8, (0.0, 0.0, 0.01)),
        (0.35, (0.0, 0.0, -0.02)),
    ),
    "UR5": (
        (3.7, (0.0, -0.02561, 0.00193)),
        (8.393, (0.2125, 0.0, 0.11336)),
        (2.33, (0.15, 0.0, 0.0265)),
        (1.219, (0.0, -0.0018, 0.01634)),
        (1.219, (0.0, 0.0018, 0.01634)),
        (0.1879, (0.0, 0.0, -0.001159)),
    ),
    "UR10": (
        (7.1, (0.021, 0.0, 0.027)),
        (12.7, (0.38, 0.0, 0.158)),
        (4.27, (0.24, 0.0, 0.068)),
        (2.0, (0.0, 0.007, 0.018)),
        (2.0, (0.0, 0.007, 0.018)),
        (0.365, (0.0, 0.0, -0.026)),
    ),
}


def _link_inertia(ur: URModel, link: int, mass: float) -> np.ndarray:
    """The assumed rotational inertia of ``link`` (0-based) about its centre [kg m^2]."""
    radius = (
        ur.radius_base,
        ur.radius_upper_arm,
        ur.radius_forearm,
        ur.radius_wrist,
        ur.radius_wrist,
        ur.radius_wrist,
    )[link]
    inertia = np.eye(3) * (0.4 * mass * radius * radius)
    length = abs(ur.dh_a[link])
    if length:  # the tube along the DH x axis: a rod's m L^2 / 12 across it
        rod = mass * length * length / 12.0
        inertia[1, 1] += rod
        inertia[2, 2] += rod
    return inertia


class Dynamics:
    """Mass matrix, gravity, Coriolis torques and TCP Jacobian of one UR model.

    Holds one pinocchio model/data pair with the current payload: not for several threads.
    """

    def __init__(self, model: str | URModel) -> None:
        self.ur = get_model(model)
        if self.ur.name not in LINK_DYNAMICS:
            raise ValueError(f"no dynamic parameters for UR model {self.ur.name!r}")
        self.model = Kinematics._build(self.ur)
        self._links = []
        for i, (mass, com) in enumerate(LINK_DYNAMICS[self.ur.name]):
            dh = pin.SE3(dh_matrix(0.0, self.ur.dh_d[i], self.ur.dh_a[i], self.ur.dh_alpha[i]))
            centre = dh.act(np.array(com))  # the DH-frame centre, in the joint's frame
            rotation = dh.rotation
            inertia = rotation @ _link_inertia(self.ur, i, mass) @ rotation.T
            self._links.append(pin.Inertia(mass, centre, inertia))
        self._flange = self.model.frames[self.model.getFrameId("flange")].placement
        self._payload: tuple[float, tuple[float, ...]] | None = None
        self.set_payload(0.0, (0.0, 0.0, 0.0))

    def set_payload(self, mass: float, cog: Sequence[float]) -> None:
        """The payload: ``mass`` [kg] at ``cog`` [m] in the flange frame (a point mass)."""
        payload = (float(mass), tuple(float(c) for c in cog))
        if payload == self._payload:
            return  # every query sets the program's payload: rebuild only when it changed
        self._payload = payload
        for i, link in enumerate(self._links):
            self.model.inertias[i + 1] = link.copy()
        if mass > 0.0:
            centre = self._flange.act(np.asarray(cog, dtype=float))
            point = pin.Inertia(float(mass), centre, np.zeros((3, 3)))
            self.model.inertias[6] = self.model.inertias[6] + point
        self.data = self.model.createData()

    def _gravity_vector(self, gravity: Sequence[float] | None) -> None:
        # UR's set_gravity(d) gives the direction *opposite* to the pull (upwards).
        up = np.array([0.0, 0.0, STANDARD_GRAVITY] if gravity is None else gravity, dtype=float)
        self.model.gravity = pin.Motion(-up, np.zeros(3))

    def mass_matrix(self, q: Sequence[float]) -> np.ndarray:
        """The joint-space mass matrix at ``q`` [kg m^2], symmetric 6x6."""
        matrix = pin.crba(self.model, self.data, np.asarray(q, dtype=float))
        return np.triu(matrix) + np.triu(matrix, 1).T  # crba fills the upper triangle

    def coriolis_torques(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """Coriolis and centrifugal joint torques ``C(q, qd) qd`` [N m]."""
        self.model.gravity = pin.Motion.Zero()
        return pin.rnea(
            self.model,
            self.data,
            np.asarray(q, dtype=float),
            np.asarray(qd, dtype=float),
            np.zeros(6),
        ).copy()

    def inverse_dynamics(self, q, qd, qdd, gravity: Sequence[float] | None = None) -> np.ndarray:
        """Joint torques for ``q`` [rad], ``qd`` [rad/s], ``qdd`` [rad/s^2] [N m]."""
        self._gravity_vector(gravity)
        return pin.rnea(
            self.model,
            self.data,
            np.asarray(q, dtype=float),
            np.asarray(qd, dtype=float),
            np.asarray(qdd, dtype=float),
        ).copy()

    def jacobian(self, q: Sequence[float], tcp: Sequence[float]) -> np.ndarray:
        """The TCP's 6x6 Jacobian in the base frame at ``q`` with ``tcp`` [m, rad]."""
        frame = self.model.getFrameId("flange")
        q_array = np.asarray(q, dtype=float)
        pin.computeJointJacobians(self.model, self.data, q_array)
        pin.updateFramePlacements(self.model, self.data)
        flange = self.data.oMf[frame]
        jac = pin.getFrameJacobian(self.model, self.data, frame, pin.LOCAL_WORLD_ALIGNED)
        # Shift the linear rows from the flange origin to the TCP: v_tcp = v - r x w.
        offset = flange.rotation @ pose_to_matrix(tcp)[:3, 3]
        shifted = jac.copy()
        shifted[:3] = jac[:3] - pin.skew(offset) @ jac[3:]
        return shifted

    def jacobian_time_derivative(
        self, q: Sequence[float], qd: Sequence[float], tcp: Sequence[float]
    ) -> np.ndarray:
        """d/dt of ``jacobian(q, tcp)`` moving at joint speeds ``qd`` [m/s, rad/s per rad]."""
        frame = self.model.getFrameId("flange")
        q_array = np.asarray(q, dtype=float)
        qd_array = np.asarray(qd, dtype=float)
        pin.computeJointJacobiansTimeVariation(self.model, self.data, q_array, qd_array)
        pin.updateFramePlacements(self.model, self.data)
        flange = self.data.oMf[frame]
        jac = pin.getFrameJacobian(self.model, self.data, frame, pin.LOCAL_WORLD_ALIGNED)
        djac = pin.getFrameJacobianTimeVariation(
            self.model, self.data, frame, pin.LOCAL_WORLD_ALIGNED
        )
        # The TCP shift r turns with the flange (dr/dt = w x r), so the derivative of
        # J_lin - skew(r) J_ang has a term in dr/dt as well.
        offset = flange.rotation @ pose_to_matrix(tcp)[:3, 3]
        omega = jac[3:] @ qd_array
        shifted = djac.copy()
        turning = pin.skew(np.cross(omega, offset)) @ jac[3:]
        shifted[:3] = djac[:3] - pin.skew(offset) @ djac[3:] - turning
        return shifted
