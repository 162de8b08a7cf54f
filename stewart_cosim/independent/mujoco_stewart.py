"""An independent MuJoCo model of the Stewart platform, for checking ``stewart_model``.

Nothing here imports the equations of :mod:`stewart_model.dynamics`: the MJCF model
below is built from the *parameters* of a :class:`stewart_model.Platform` only, and
MuJoCo's own rigid-body algorithms (composite inertia, recursive Newton-Euler,
constraint solver) do the dynamics. The only things taken from ``stewart_model``
are the parameter object and :func:`stewart_model.rotations.rotation` (the Cardan
convention of ``fmus/INTERFACE.md``, ``R = Rz(psi) Ry(theta) Rx(phi)``), which is
checked against MuJoCo's own hinge chain in the tests.

Model (MJCF built by :func:`build_mjcf`)
----------------------------------------
* ``payload``: child of the world with a free joint; its frame is P (origin at
  ``geometry.home_position`` at home, not rotated); ``<inertial>`` with the mass,
  the centre of mass ``payload.com`` (in P) and the full inertia tensor about the
  centre of mass in P axes (``fullinertia``). Its free joint comes first: ``qpos[0:7]``
  = [position of P's origin in O, quaternion of P], ``qvel[0:6]`` = [velocity of P's
  origin in O, angular velocity in *P* axes] (MuJoCo's free-joint convention).
* per leg ``i``: a body ``lower{i}`` at the base joint ``b_i``, its z axis along the
  home leg axis (``zaxis``), with a ``ball`` joint at its origin and its inertial at
  ``(0, 0, lower_com_distance)``, ``diaginertia = (I_t, I_t, I_axial)``; its child
  ``upper{i}`` with origin at the payload joint at home (``(0, 0, l_home)`` in the
  lower body's frame), a ``slide`` joint along z (positive extends the leg) with
  ``stiffness = k_i``, ``damping = c_i`` and ``springref = l0_i - l_home_i`` (MuJoCo's
  joint spring is ``-stiffness (q - springref)`` and a slide joint's ``q`` is its
  displacement from the model configuration, here the home pose: so the spring is
  unloaded when the leg has its free length; with ``l0 = l_home``, ``springref = 0``),
  and its inertial at ``(0, 0, -upper_com_distance)`` (towards the base).
* closing the six loops: ``<connect body1="upper{i}" body2="payload" anchor="0 0 0">``,
  the upper body's end point (the payload joint) held to the payload point that
  coincides with it at home (MuJoCo computes that second anchor from ``qpos0``).
  Each leg keeps one zero-stiffness freedom, its spin about its own axis (the ball
  joint's third rotation): 30 dofs - 18 constraint rows = 6 payload + 6 leg spins.
* base: either the world itself (``moving_base=False``), or (``moving_base=True``)
  a heavy body ``base`` carrying the legs, with joints slide x, slide y, slide z,
  hinge z, hinge y, hinge x (MuJoCo applies a body's joints in order, each in the
  frame left by the previous ones, so ``R_B = Rz(psi) Ry(theta) Rx(phi)`` and the
  hinges rotate about B's translated origin: the six joint coordinates are exactly
  the INTERFACE.md base pose, in the order x, y, z, psi, theta, phi, and their
  velocities and accelerations are the Cardan rates of ``BaseMotion``). Its motion
  is *prescribed dynamically*: mass ``base_mass`` and inertia ``base_inertia`` about
  its origin, and before each step the generalised force ``M_b a_des(t + dt/2)`` plus
  a one-shot correction for the legs' reaction (one extra ``mj_forward``, see
  :meth:`MujocoStewart.simulate`). The residual error is ~(coupled inertia /
  base inertia)^2: with the default 1e5 kg and 1e4 kg m^2 the base acceleration
  tracks the prescribed one to ~5e-8 relative (measured, returned as
  ``Response.base_tracking_error``) and the base pose to ~1e-9.
  A mocap body was not used: MuJoCo treats mocap bodies as having zero velocity
  and acceleration, which would drop exactly the base-coupling terms under test.

Soft constraints (MuJoCo has no hard ones)
------------------------------------------
``solref = (timeconst, dampratio) = (1e-4 s, 1)`` and
``solimp = (0.9999, 0.9999, 0.001, 0.5, 2)`` (constant impedance d = 0.9999, the
largest MuJoCo allows, so the softness does not depend on the violation). For a
single constraint row MuJoCo's constraint acceleration is
``(1 - d) a_unconstrained + d a_ref`` (for several rows the same blend through
``A (A + R)^-1``, ``R = (1 - d)/d diag(A)``), with ``a_ref = -b r_dot - k r - J_dot v``
(MuJoCo 4.0.1 puts ``J_dot v`` into ``efc_aref``: at a consistent state with
velocity ``efc_aref`` equals our finite-difference ``-J_dot v``, checked),
``b = 2/(d timeconst)``, ``k = 1/(d^2 timeconst^2 dampratio^2)`` ~ 1e8 s^-2: the loop
closures behave as critically damped modes at ~1e4 rad/s (65 times the highest
platform mode, 152 rad/s) and leak a fraction ~1e-4 of the unconstrained
acceleration. Measured effect on the platform modes: -1.1e-7 relative
(-1.8e-6 at timeconst 4e-4 s, -3.1e-8 at 5e-5 s: it scales as timeconst^2; see
:func:`softness_study`). MuJoCo's ``refsafe`` needs ``timeconst >= 2 timestep``.
In a simulation the leak only costs a violation ~1e-10 m (the ``k r`` term takes
it up within ~1e-4 s), but ``data.qacc`` *at a given consistent state* (``r = 0``)
is off the rigid constrained acceleration by ~2e-4 relative. For instantaneous
accelerations :meth:`MujocoStewart.rigid_accelerations` therefore solves the rigid
(KKT) problem itself from MuJoCo's mass matrix, smooth forces, constraint Jacobian
and a finite-difference ``J_dot v``.

Integrator: ``RK4`` with ``timestep = 2e-5`` s (``omega dt`` = 3e-3 for the
highest platform mode and 0.2 for the constraint modes); halving it changes a
0.3 s free response by < 1e-14 m and 1e-14 rad. (``Euler`` at the same step is first order: 1e-3
relative deviation in a 0.3 s free response.) MuJoCo 4.0.1's ``mjd_transitionFD``
refuses ``RK4``: see :meth:`MujocoStewart.eigenvalues`.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from stewart_model import Platform
from stewart_model.rotations import rotation

__all__ = [
    "TIMESTEP",
    "TIMECONST",
    "DAMPRATIO",
    "IMPEDANCE",
    "build_mjcf",
    "MujocoStewart",
    "MjMode",
    "Response",
    "cardan_from_matrix",
    "softness_study",
]

TIMESTEP = 2e-5
TIMECONST = 1e-4
DAMPRATIO = 1.0
IMPEDANCE = 0.9999  # mujoco.mjMAXIMP
POSE_LABELS = ("x", "y", "z", "phi", "theta", "psi")
# base joint coordinates are (x, y, z, psi, theta, phi): index into the pose vector
_BASE_JOINT_TO_POSE = (0, 1, 2, 5, 4, 3)


def _f(x) -> str:
    return " ".join(repr(float(v)) for v in np.atleast_1d(x))


def build_mjcf(
    platform: Platform,
    *,
    moving_base: bool = False,
    damping: bool = True,
    motors: bool = False,
    timestep: float = TIMESTEP,
    integrator: str = "RK4",
    timeconst: float = TIMECONST,
    dampratio: float = DAMPRATIO,
    impedance: float = IMPEDANCE,
    base_mass: float = 1e5,
    base_inertia: float = 1e4,
) -> str:
    """MJCF text of the platform (see the module docstring for the model).

    Parameters
    ----------
    platform : Platform
    moving_base : bool
        False: the legs hang from the world (fixed base). True: from a heavy ``base``
        body with six joints (x, y, z, hinge z, hinge y, hinge x).
    damping : bool
        False sets the leg dampers to zero (undamped modes).
    motors : bool
        Add a ``motor`` actuator on each slide joint (``ctrl`` = leg force [N]).
    timestep, integrator, timeconst, dampratio, impedance
        Integrator and loop-closure softness (``solref``, ``solimp``).
    base_mass, base_inertia
        Mass [kg] and (isotropic) inertia [kg m^2] of the moving base.
    """
    g, pl, lg = platform.geometry, platform.payload, platform.legs
    b, p, home = np.asarray(g.base_joints), np.asarray(g.payload_joints), np.asarray(g.home_position)
    lh = g.home_lengths()
    n0 = (home + p - b) / lh[:, None]
    I = np.asarray(pl.inertia)
    c = np.asarray(lg.damping) if damping else np.zeros(6)
    out = [
        '<mujoco model="stewart_independent">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{timestep!r}" integrator="{integrator}" gravity="{_f(platform.gravity)}"'
        ' jacobian="dense" solver="Newton" tolerance="1e-14" iterations="100" ls_tolerance="1e-12"/>',
        "  <default>",
        f'    <equality solref="{timeconst!r} {dampratio!r}" solimp="{impedance!r} {impedance!r} 0.001 0.5 2"/>',
        "  </default>",
        "  <worldbody>",
        f'    <body name="payload" pos="{_f(home)}">',
        '      <freejoint name="payload"/>',
        f'      <inertial pos="{_f(pl.com)}" mass="{pl.mass!r}" '
        f'fullinertia="{_f([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}"/>',
        "    </body>",
    ]
    ind = "    "
    if moving_base:
        out += [
            '    <body name="base" pos="0 0 0">',
            '      <joint name="base_x" type="slide" axis="1 0 0"/>',
            '      <joint name="base_y" type="slide" axis="0 1 0"/>',
            '      <joint name="base_z" type="slide" axis="0 0 1"/>',
            '      <joint name="base_psi" type="hinge" axis="0 0 1"/>',
            '      <joint name="base_theta" type="hinge" axis="0 1 0"/>',
            '      <joint name="base_phi" type="hinge" axis="1 0 0"/>',
            f'      <inertial pos="0 0 0" mass="{base_mass!r}" diaginertia="{_f([base_inertia] * 3)}"/>',
        ]
        ind = "      "
    It_d, Ia_d = float(lg.lower_inertia[1]), float(lg.lower_inertia[0])
    It_u, Ia_u = float(lg.upper_inertia[1]), float(lg.upper_inertia[0])
    for i in range(6):
        springref = float(lg.free_length[i] - lh[i])
        out += [
            f'{ind}<body name="lower{i}" pos="{_f(b[i])}" zaxis="{_f(n0[i])}">',
            f'{ind}  <joint name="ball{i}" type="ball"/>',
            f'{ind}  <inertial pos="0 0 {lg.lower_com_distance!r}" mass="{lg.lower_mass!r}" '
            f'diaginertia="{_f([It_d, It_d, Ia_d])}"/>',
            f'{ind}  <body name="upper{i}" pos="0 0 {float(lh[i])!r}">',
            f'{ind}    <joint name="slide{i}" type="slide" axis="0 0 1" stiffness="{float(lg.stiffness[i])!r}" '
            f'springref="{springref!r}" damping="{float(c[i])!r}"/>',
            f'{ind}    <inertial pos="0 0 {-lg.upper_com_distance!r}" mass="{lg.upper_mass!r}" '
            f'diaginertia="{_f([It_u, It_u, Ia_u])}"/>',
            f"{ind}  </body>",
            f"{ind}</body>",
        ]
    if moving_base:
        out.append("    </body>")
    out += ["  </worldbody>", "  <equality>"]
    out += [f'    <connect name="close{i}" body1="upper{i}" body2="payload" anchor="0 0 0"/>' for i in range(6)]
    out.append("  </equality>")
    if motors:
        out.append("  <actuator>")
        out += [f'    <motor name="leg{i}" joint="slide{i}" gear="1"/>' for i in range(6)]
        out.append("  </actuator>")
    out.append("</mujoco>")
    return "\n".join(out)


def cardan_from_matrix(R) -> np.ndarray:
    """Cardan angles (phi, theta, psi) of ``R = Rz(psi) Ry(theta) Rx(phi)``."""
    R = np.asarray(R).reshape(3, 3)
    return np.array([np.arctan2(R[2, 1], R[2, 2]), -np.arcsin(np.clip(R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0])])


def _quat_from_matrix(R) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(np.asarray(R, float).reshape(9)))
    return q


def _matrix_from_quat(q) -> np.ndarray:
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.asarray(q, float))
    return R.reshape(3, 3)


def _min_rotation_quat(n) -> np.ndarray:
    """Quaternion of the smallest rotation taking e_z to the unit vector ``n`` (no spin)."""
    q = np.array([1.0 + n[2], -n[1], n[0], 0.0])
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class MjMode:
    """One vibration mode of the linearised MuJoCo model."""

    frequency: float  #: |lambda| [rad/s]
    damping_ratio: float  #: -Re(lambda)/|lambda|
    shape: np.ndarray  #: payload pose participation (rotations x 0.1 m), largest entry +1
    label: str


@dataclass
class Response:
    """A simulated history, sampled every ``sample_dt``."""

    t: np.ndarray  #: (n,) times [s]
    pose: np.ndarray  #: (n, 6) payload pose (INTERFACE.md convention)
    base_pose: np.ndarray | None = None  #: (n, 6) actual base pose (moving base only)
    base_tracking_error: float = 0.0  #: max |base acceleration - prescribed| / max |prescribed|
    max_violation: float = 0.0  #: largest loop-closure violation seen [m]


class MujocoStewart:
    """The MuJoCo model of one platform, with state setting and analyses.

    Parameters are those of :func:`build_mjcf`.
    """

    def __init__(self, platform: Platform, **kwargs):
        self.platform = platform
        self.moving_base = bool(kwargs.get("moving_base", False))
        self.xml = build_mjcf(platform, **kwargs)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._scratch = mujoco.MjData(m)
        jid = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)  # noqa: E731
        bid = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)  # noqa: E731
        self.payload_body = bid("payload")
        pj = jid("payload")
        self.pq, self.pv = int(m.jnt_qposadr[pj]), int(m.jnt_dofadr[pj])
        assert self.pq == 0 and self.pv == 0
        self.lower_body = [bid(f"lower{i}") for i in range(6)]
        self.upper_body = [bid(f"upper{i}") for i in range(6)]
        self.ball_q = [int(m.jnt_qposadr[jid(f"ball{i}")]) for i in range(6)]
        self.ball_v = [int(m.jnt_dofadr[jid(f"ball{i}")]) for i in range(6)]
        self.slide_q = [int(m.jnt_qposadr[jid(f"slide{i}")]) for i in range(6)]
        self.slide_v = [int(m.jnt_dofadr[jid(f"slide{i}")]) for i in range(6)]
        self.leg_dofs = np.array(sorted(sum(([*range(a, a + 3)] for a in self.ball_v), []) + self.slide_v))
        if self.moving_base:
            names = ("base_x", "base_y", "base_z", "base_psi", "base_theta", "base_phi")
            self.base_q = np.array([int(m.jnt_qposadr[jid(n)]) for n in names])
            self.base_v = np.array([int(m.jnt_dofadr[jid(n)]) for n in names])
            self.base_body = bid("base")
        else:
            self.base_q = self.base_v = np.zeros(0, dtype=int)
        self.free_dofs = np.array([j for j in range(m.nv) if j not in set(self.base_v.tolist())])
        # rest orientation of each lower body relative to its parent (z along the home leg axis)
        self.lower_R0 = [_matrix_from_quat(m.body_quat[b]) for b in self.lower_body]
        self.home_lengths = platform.geometry.home_lengths()
        mujoco.mj_forward(m, self.data)

    # ------------------------------------------------------------------ state
    @staticmethod
    def _base_joint_vector(base6) -> np.ndarray:
        """Pose-ordered (x, y, z, phi, theta, psi) vector -> joint order (x, y, z, psi, theta, phi)."""
        return np.asarray(base6, float)[list(_BASE_JOINT_TO_POSE)]

    def set_state(self, payload_pose, payload_twist=None, base_pose=None, base_rates=None, data=None):
        """Set a constraint-consistent state by inverse kinematics.

        The payload free joint gets the pose; each leg's ball joint the smallest
        rotation that takes its home axis to the new leg axis (zero spin), its slide
        the length change. Velocities: payload twist ``[v, omega]`` (omega in O), base
        Cardan rates, and the leg velocities that make every loop-closure velocity
        ``J qvel`` zero with zero absolute leg spin (solved from MuJoCo's constraint
        Jacobian).
        Returns the largest remaining violation (position [m], velocity [m/s]).
        """
        m = self.model
        d = self.data if data is None else data
        pose = np.asarray(payload_pose, float)
        bpose = np.zeros(6) if base_pose is None else np.asarray(base_pose, float)
        if np.any(bpose != 0) and not self.moving_base:
            raise ValueError("base motion needs moving_base=True")
        mujoco.mj_resetData(m, d)
        Rp = rotation(pose[3:])
        Rb = rotation(bpose[3:])
        d.qpos[0:3] = self.platform.geometry.home_position + pose[:3]
        d.qpos[3:7] = _quat_from_matrix(Rp)
        if self.moving_base:
            d.qpos[self.base_q] = self._base_joint_vector(bpose)
        g = self.platform.geometry
        tp = g.home_position + pose[:3] + np.asarray(g.payload_joints) @ Rp.T
        tb = bpose[:3] + np.asarray(g.base_joints) @ Rb.T
        for i in range(6):
            L = tp[i] - tb[i]
            li = np.linalg.norm(L)
            n_loc = (Rb @ self.lower_R0[i]).T @ (L / li)
            d.qpos[self.ball_q[i]:self.ball_q[i] + 4] = _min_rotation_quat(n_loc)
            d.qpos[self.slide_q[i]] = li - self.home_lengths[i]
        d.qvel[:] = 0.0
        if payload_twist is not None or base_rates is not None:
            tw = np.zeros(6) if payload_twist is None else np.asarray(payload_twist, float)
            d.qvel[0:3] = tw[:3]
            d.qvel[3:6] = Rp.T @ tw[3:]
            if base_rates is not None:
                d.qvel[self.base_v] = self._base_joint_vector(base_rates)
            mujoco.mj_forward(m, d)
            J = self.constraint_jacobian(d)
            legs = self.leg_dofs
            other = np.array([j for j in range(m.nv) if j not in set(legs.tolist())])
            # Zero *absolute* spin: the lower body's angular velocity along its axis,
            # base angular velocity plus the ball joint's (qvel of a ball joint is in
            # the lower body's own axes, z = leg axis), must vanish. The spin is a
            # conserved free coordinate (ideal joints on the axis exert no axial
            # moment), but not a harmless one: a spinning leg that swings exerts the
            # gyroscopic moment I_axial s (omega x n) on its joints. Our model
            # assumes s = 0 (only the transverse inertia enters).
            spin = np.zeros((6, m.nv))
            spin_rhs = np.zeros(6)
            if self.moving_base:
                wb = np.array(d.cvel[self.base_body][:3])  # base angular velocity in O
            for i in range(6):
                spin[i, self.ball_v[i] + 2] = 1.0
                if self.moving_base:
                    spin_rhs[i] = -float(d.xmat[self.lower_body[i]].reshape(3, 3)[:, 2] @ wb)
            A = np.vstack([J[:, legs], spin[:, legs]])
            rhs = np.concatenate([-J[:, other] @ d.qvel[other], spin_rhs])
            d.qvel[legs] = np.linalg.solve(A, rhs)
        mujoco.mj_forward(m, d)
        J = self.constraint_jacobian(d)
        return float(np.max(np.abs(d.efc_pos))), float(np.max(np.abs(J @ d.qvel)))

    def constraint_jacobian(self, d=None) -> np.ndarray:
        d = self.data if d is None else d
        return np.array(d.efc_J).reshape(d.nefc, self.model.nv).copy()

    def payload_pose(self, d=None) -> np.ndarray:
        """INTERFACE.md pose of the payload: P's origin minus its home, Cardan angles."""
        d = self.data if d is None else d
        return np.concatenate(
            [d.qpos[0:3] - self.platform.geometry.home_position, cardan_from_matrix(_matrix_from_quat(d.qpos[3:7]))]
        )

    def base_pose(self, d=None) -> np.ndarray:
        d = self.data if d is None else d
        out = np.zeros(6)
        if self.moving_base:
            out[list(_BASE_JOINT_TO_POSE)] = d.qpos[self.base_q]
        return out

    def payload_twist(self, d=None) -> np.ndarray:
        """``[v, omega]`` of P, both in O."""
        d = self.data if d is None else d
        R = _matrix_from_quat(d.qpos[3:7])
        return np.concatenate([d.qvel[0:3], R @ d.qvel[3:6]])

    def leg_lengths(self, d=None) -> np.ndarray:
        d = self.data if d is None else d
        return np.array([np.linalg.norm(d.xpos[u] - d.xpos[lo]) for u, lo in zip(self.upper_body, self.lower_body)])

    # ------------------------------------------------------------------ linear analysis
    def eigenvalues(self, eps: float = 1e-6, method: str = "forward"):
        """Continuous-time eigenvalues and eigenvectors about the current state.

        The state is ``[dq (tangent space, nv), qvel (nv)]``.

        ``method="forward"`` (default): the continuous Jacobian
        ``A = [[0, I], [d qacc/d q, d qacc/d qvel]]`` by centred differences of
        ``mj_forward``'s ``qacc`` (positions perturbed with ``mj_integratePos``);
        about a state at rest the tangent coordinates obey ``dq_dot = qvel`` to first
        order, so this is the exact linearisation, free of integrator error.

        ``method="transition"``: ``mujoco.mjd_transitionFD`` (centred) gives the
        one-step map ``A_d`` ~ ``expm(A dt)`` and ``lambda = log(z) / dt``
        (principal branch, |Im lambda| dt < pi for every mode here). It carries
        the integrator's error (O(omega dt) on damping for ``Euler``); MuJoCo 4.0.1's
        ``mjd_transitionFD`` refuses ``RK4``, so use a model built with
        ``integrator="Euler"`` or ``"implicit"``.
        """
        m, d = self.model, self.data
        nv = m.nv
        if method == "transition":
            if m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4:
                raise ValueError("mjd_transitionFD does not support RK4: build with integrator='Euler'")
            nx = 2 * nv + m.na
            Ad = np.zeros((nx, nx))
            mujoco.mjd_transitionFD(m, d, eps, True, Ad, None, None, None)
            z, V = np.linalg.eig(Ad)
            lam = np.log(z.astype(complex)) / m.opt.timestep
            return lam, V
        if method != "forward":
            raise ValueError(f"unknown method {method!r}")
        s = self._scratch
        A = np.zeros((2 * nv, 2 * nv))
        A[:nv, nv:] = np.eye(nv)
        for j in range(2 * nv):
            acc = []
            for sgn in (1.0, -1.0):
                mujoco.mj_copyData(s, m, d)
                if j < nv:
                    dq = np.zeros(nv)
                    dq[j] = 1.0
                    mujoco.mj_integratePos(m, s.qpos, dq, sgn * eps)
                else:
                    s.qvel[j - nv] += sgn * eps
                mujoco.mj_forward(m, s)
                acc.append(s.qacc.copy())
            A[nv:, j] = (acc[0] - acc[1]) / (2 * eps)
        lam, V = np.linalg.eig(A)
        return lam, V

    def modes(self, eps: float = 1e-6, length_scale: float = 0.1, method: str = "forward"):
        """Platform modes about the home pose, sorted by frequency.

        Classification of the ``2 nv`` eigenvalues: the 36 of the 18 loop-closure
        rows sit near ``1/timeconst`` (|lambda| > 0.5/timeconst), the 12 of the six
        leg spins at ~0 (|lambda| < 1 rad/s: zero stiffness, zero damping); the
        remaining 12 must be six conjugate pairs (or, overdamped, real pairs) and
        are the platform modes. Any other count raises, with the spectrum.

        Returns
        -------
        modes : list of MjMode
        info : dict
            ``n_constraint``, ``n_spin``, ``constraint_min`` (smallest constraint-mode
            |lambda| [rad/s]), ``spin_max`` (largest spin-mode |lambda|), ``lambda``.
        """
        m = self.model
        self.set_state(np.zeros(6))
        lam, V = self.eigenvalues(eps, method)
        tc = float(m.eq_solref[0, 0])
        a = np.abs(lam)
        is_c = a > 0.5 / tc
        is_s = a < 1.0
        keep = ~(is_c | is_s)
        info = {
            "n_constraint": int(is_c.sum()),
            "n_spin": int(is_s.sum()),
            "constraint_min": float(a[is_c].min()) if is_c.any() else np.nan,
            "spin_max": float(a[is_s].max()) if is_s.any() else np.nan,
            "lambda": lam,
        }
        if keep.sum() != 12 or is_c.sum() != 36 or is_s.sum() != 12:
            raise RuntimeError(
                f"unexpected spectrum: {int(is_c.sum())} constraint, {int(is_s.sum())} spin, "
                f"{int(keep.sum())} platform eigenvalues: {np.sort_complex(lam)}"
            )
        out = []
        for k in np.flatnonzero(keep):
            if lam[k].imag < 0:
                continue
            v = V[:6, k]  # payload free joint, tangent: [dx in O, dtheta in P (= O at home)]
            shape = v * np.array([1, 1, 1, length_scale, length_scale, length_scale])
            j = int(np.argmax(np.abs(shape)))
            shape = np.real(shape / shape[j])
            label = "+".join(POSE_LABELS[i] for i in range(6) if abs(shape[i]) > 0.2)
            out.append(MjMode(float(abs(lam[k])), float(-lam[k].real / abs(lam[k])), shape, label))
        if len(out) != 6:
            raise RuntimeError(f"expected six oscillatory platform modes, got {len(out)}: {lam[keep]}")
        return sorted(out, key=lambda mo: mo.frequency), info

    # ------------------------------------------------------------------ simulation
    def simulate(
        self,
        payload_pose0,
        duration: float,
        sample_dt: float,
        base_acceleration=None,
        Fa=None,
        base_velocity0=None,
        track_every: int = 1,
    ) -> Response:
        """Integrate from a payload offset (at rest) and sample the payload pose.

        Parameters
        ----------
        payload_pose0 : (6,) array_like
            Initial payload pose; the legs are set by :meth:`set_state`.
        duration, sample_dt : float
            Length [s] and sampling interval [s] (a multiple of the timestep).
        base_acceleration : callable or None
            ``t -> (6,)`` prescribed base pose acceleration (pose order, Cardan
            second derivatives), base starting at home and at rest; needs
            ``moving_base=True``. Before each step the base dofs get the generalised
            force ``M_b a_des(t + dt/2)``; one ``mj_forward`` then measures the
            base acceleration this produces (the legs' reaction) and the force is
            corrected by ``M_b`` times the shortfall.
        Fa : (6,) array_like or None
            Constant leg forces [N] on the slide joints (positive extends).
        base_velocity0 : (6,) array_like or None
            Initial base pose rates (Cardan rates for the rotations), the payload at
            rest and the legs' velocities consistent with both (:meth:`set_state`):
            ``a sin(w t)`` has no drift if it starts with the rate ``a w``.
        track_every : int
            Check the corrected base force every ``track_every`` samples (one extra
            ``mj_forward``; ``Response.base_tracking_error`` is the largest error seen).
        """
        m, d = self.model, self.data
        dt = m.opt.timestep
        every = int(round(sample_dt / dt))
        assert abs(every * dt - sample_dt) < 1e-12 * sample_dt
        n_samples = int(round(duration / sample_dt)) + 1
        if base_velocity0 is not None and not self.moving_base:
            raise ValueError("base_velocity0 needs moving_base=True")
        self.set_state(payload_pose0, base_rates=base_velocity0)
        fa = np.zeros(6) if Fa is None else np.asarray(Fa, float)
        if base_acceleration is not None and not self.moving_base:
            raise ValueError("base_acceleration needs moving_base=True")
        if self.moving_base:
            Mb = np.array([m.body_mass[self.base_body]] * 3 + [m.body_inertia[self.base_body][0]] * 3)
        t = np.arange(n_samples) * sample_dt
        poses = np.empty((n_samples, 6))
        bposes = np.empty((n_samples, 6)) if self.moving_base else None
        poses[0] = self.payload_pose()
        if self.moving_base:
            bposes[0] = self.base_pose()
        track_err, track_ref, viol = 0.0, 0.0, 0.0
        scratch = self._scratch
        step = 0
        for k in range(1, n_samples):
            for j in range(every):
                d.qfrc_applied[:] = 0.0
                d.qfrc_applied[self.slide_v] = fa
                if base_acceleration is not None:
                    a_des = self._base_joint_vector(base_acceleration((step + 0.5) * dt))
                    d.qfrc_applied[self.base_v] = Mb * a_des
                    mujoco.mj_copyData(scratch, m, d)
                    mujoco.mj_forward(m, scratch)
                    d.qfrc_applied[self.base_v] += Mb * (a_des - scratch.qacc[self.base_v])
                    if j == 0 and k % track_every == 0:  # spot check of the corrected force
                        mujoco.mj_copyData(scratch, m, d)
                        mujoco.mj_forward(m, scratch)
                        track_err = max(track_err, float(np.max(np.abs(scratch.qacc[self.base_v] - a_des))))
                        track_ref = max(track_ref, float(np.max(np.abs(a_des))))
                mujoco.mj_step(m, d)
                step += 1
            poses[k] = self.payload_pose()
            if self.moving_base:
                bposes[k] = self.base_pose()
            viol = max(viol, float(np.max(np.abs(d.efc_pos))) if d.nefc else 0.0)
        return Response(t, poses, bposes, track_err / track_ref if track_ref > 0 else 0.0, viol)

    # ------------------------------------------------------------------ rigid accelerations
    def rigid_accelerations(self, payload_pose, payload_twist, base=None, Fa=None, wrench=None, eps: float = 1e-6):
        """Payload twist rates ``[v_dot, omega_dot]`` (in O) with *rigid* loop closures.

        Sets the state by :meth:`set_state`, then solves the KKT system

            [M_uu  J_u^T] [a_u]   [f_u - M_ub a_b      ]
            [J_u   0    ] [ -l] = [-J_dot v - J_b a_b  ]

        with MuJoCo's mass matrix ``M`` (``mj_fullM``), smooth forces ``qfrc_smooth``
        (springs, dampers, bias forces, gravity, applied forces), constraint Jacobian
        ``J`` (``efc_J``) and ``J_dot v`` by a centred difference of ``J(q) v`` along
        ``mj_integratePos(q, v, +-eps)``; ``u`` are the free dofs (payload and legs),
        ``b`` the base dofs with their prescribed Cardan accelerations.

        Parameters
        ----------
        base : stewart_model.BaseMotion or None
        Fa : (6,) leg forces [N] (applied on the slide joints); wrench : (6,) force at
            the payload centre of mass and torque, in O (``xfrc_applied``).
        """
        m, d = self.model, self.data
        bpose = None if base is None else base.pose
        brates = None if base is None else base.velocity
        self.set_state(payload_pose, payload_twist, bpose, brates)
        d.qfrc_applied[:] = 0.0
        if Fa is not None:
            d.qfrc_applied[self.slide_v] = np.asarray(Fa, float)
        if wrench is not None:
            d.xfrc_applied[self.payload_body] = np.asarray(wrench, float)
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        f = d.qfrc_smooth.copy()
        J = self.constraint_jacobian(d)
        v = d.qvel.copy()
        Jv = []
        s = self._scratch
        for sgn in (1.0, -1.0):
            mujoco.mj_copyData(s, m, d)
            mujoco.mj_integratePos(m, s.qpos, v, sgn * eps)
            mujoco.mj_forward(m, s)
            Jv.append(self.constraint_jacobian(s) @ v)
        Jdv = (Jv[0] - Jv[1]) / (2 * eps)
        u, bdofs = self.free_dofs, self.base_v
        ab = self._base_joint_vector(base.acceleration) if (base is not None and self.moving_base) else np.zeros(len(bdofs))
        nu, nc = len(u), J.shape[0]
        K = np.zeros((nu + nc, nu + nc))
        K[:nu, :nu] = M[np.ix_(u, u)]
        K[:nu, nu:] = J[:, u].T
        K[nu:, :nu] = J[:, u]
        rhs = np.concatenate([f[u] - M[np.ix_(u, bdofs)] @ ab, -Jdv - J[:, bdofs] @ ab])
        sol = np.linalg.solve(K, rhs)
        qacc = np.zeros(m.nv)
        qacc[u] = sol[:nu]
        qacc[bdofs] = ab
        R = _matrix_from_quat(d.qpos[3:7])
        # free joint: linear acceleration of P's origin in O; angular acceleration in P axes
        # (d/dt of the body-axes angular velocity; R times it is omega_dot in O)
        return np.concatenate([qacc[0:3], R @ qacc[3:6]])


def softness_study(platform: Platform, timeconsts=(4e-4, 2e-4, 1e-4), damping: bool = False):
    """Platform modal frequencies for several loop-closure time constants.

    Returns ``{timeconst: [frequency, ...]}``; the spread shows how much the
    constraint softness moves the platform modes.
    """
    out = {}
    for tc in timeconsts:
        ms = MujocoStewart(platform, damping=damping, timeconst=tc, timestep=min(TIMESTEP, tc / 5))
        out[tc] = [mo.frequency for mo in ms.modes()[0]]
    return out
