"""MuJoCo model of the quadrotor with an n-link cable: the independent referee for :mod:`cablequad.model.dynamics`.

The chain is described to MuJoCo as what it physically is, not through our equations of motion: a free rigid
body (the quadrotor) and n bodies nested serially, each hung from the previous mass point by a ball joint and
carrying a point mass at the far end of its link. MuJoCo then derives its own equations (composite-rigid-body mass
matrix and recursive Newton-Euler bias forces in joint coordinates) and integrates them with its own RK4.

Frames. MuJoCo's world frame *is* our inertial frame: gravity is ``0 0 g``, i.e. along +e3, so e3 points down
exactly as in the paper and no frame conversion is needed. The quadrotor body frame is our body frame (origin at
the mass centre, ``fullinertia`` J given in it, free joint not re-aligned to the principal axes).

Reference configuration of link body i (``qpos`` of its ball joint = identity): its frame has the orientation of
its parent's frame (link i-1, or the quadrotor for i = 1) and its origin at ``l_i`` along the parent's local +z
from the parent's mass point (the quadrotor centre for i = 1). The body origin *is* the mass point ``x_i``
(``<inertial pos="0 0 0">``), and the ball joint sits at ``0 0 -l_i`` in the link frame, i.e. on the parent's mass
point. Hence the link direction is the link body's local +z in world coordinates, ``q_i = R_i e3`` with ``R_i``
the link body's attitude, and ``data.xpos[link i] = x + sum_{a<=i} l_a q_a``.

Inputs. Thrust and body moment are four ``general`` actuators on a site at the quadrotor centre with gears in the
site (= body) frame: thrust ``gear="0 0 -1 0 0 0"``, moments ``0 0 0 1 0 0`` etc.; unit gain, no bias, no
dynamics, no control or force clamping. MuJoCo therefore re-evaluates the world-frame thrust ``-f R e3`` at every
RK4 stage. The body-frame disturbance Delta_R is folded into the moment controls (it enters ``eqn:Wdot`` exactly as
M does). The inertial disturbance Delta_x is ``xfrc_applied`` on the quadrotor (a world-frame force at its mass
centre, constant over the step, hence exact at every stage).

Drag (``docs/wind-and-drag.md``) is applied as what it physically is, external world-frame forces at the mass
points: a control callback (``mujoco.set_mjcb_control``, called at every RK4 stage with ``data.time`` the stage's
time and MuJoCo's own kinematics of the stage: ``xmat`` and the bodies' velocities from ``mj_objectVelocity``)
writes ``F_0 + Delta_x`` on the quadrotor and ``F_i`` on link body i into ``xfrc_applied``, with the wind given by
the caller's function of time and the force laws of :func:`cablequad.model.wind.drag_forces`. MuJoCo's own
``wind``/``density``/``viscosity`` stay off (its fluid model is another drag law).

MuJoCo state conventions used by the converters (each is checked by ``tests/test_mujoco_crosscheck.py`` against
MuJoCo's own kinematics, ``xpos``/``xmat``/``mj_objectVelocity``):

- quaternions are ``w x y z``;
- free joint: ``qpos = [x, quat(R)]``, ``qvel[0:3]`` the world-frame velocity of the body origin, ``qvel[3:6]``
  the angular velocity in the body (local) frame, i.e. our ``Omega``;
- ball joint: ``qpos`` the quaternion of the child frame relative to the parent frame, ``qvel`` the relative
  angular velocity of child w.r.t. parent expressed in the child frame.

The rotation of a link body about its own axis does not move q_i and is free. The converter picks the
deterministic *minimal-arc* relative rotation (the rotation taking the parent's +z to the link's direction about
the axis ``e3 x d``) and sets the link body's world angular velocity to the tangent ``omega_i`` exactly, i.e. zero
spin about the link axis. For a point mass with isotropic inertia and forces applied on its axis, that spin stays
zero in exact dynamics; numerically it picks up round-off noise (its size: ``docs/measurements.md``), which does
not move q_i and is projected out when reading back.
"""

from __future__ import annotations

import numpy as np

from ..model.params import Params
from ..model.state import State
from ..model.wind import drag_forces

try:  # MuJoCo is an optional dependency (extra "mujoco"); the module imports without it.
    import mujoco
except ImportError:  # pragma: no cover - exercised only where MuJoCo is missing
    mujoco = None

#: Isotropic rotational inertia given to each point mass, relative to the inertia of the subtree it closes
#: (see :func:`point_inertias`). MuJoCo needs a positive definite inertia on every moving body, so each point mass
#: is a tiny isotropic sphere. Isotropic: no gyroscopic torque, so the (physically meaningless) spin of a link body
#: about its own axis, which the converter starts at zero, stays zero in exact arithmetic. Two errors compete:
#: the sphere perturbs the link's pivot inertia ``m_i l_i^2`` by ``eps_i`` (a model error linear in eps), and it
#: leaves MuJoCo's mass matrix with one near-null spin mode per link, of eigenvalue ~eps, whose acceleration is
#: round-off in torques of the size of the subtree hanging from that joint divided by eps (noise ~1/eps, which then
#: leaks into the positions through the RK4 stages). The round-off scales with the subtree inertia
#: ``sum_{a>=i} m_a |x_a - x_{i-1}|^2``, which grows like n^3 for equal links, so a fixed absolute eps that is
#: right for n = 2 is far too small for n = 16. Against a DOP853 solution of cablequad's equations the error is
#: smallest, for every chain length tried, with eps_i at this ratio times the subtree inertia; fixed absolute
#: values are worse at one end or the other (the comparison, with its errors: ``docs/measurements.md``).
POINT_INERTIA_RATIO = 1e-12
#: Floor on the point-mass inertia (kg m^2): 10 x MuJoCo's ``mjMINVAL`` (1e-15), which the compiler rejects and at
#: which MuJoCo's factorization reports a near-singular mass matrix.
POINT_INERTIA_FLOOR = 1e-14

_QUAD, _FREE, _SITE = "quad", "quad_free", "quad_site"
_ACTUATORS = ("thrust", "moment_x", "moment_y", "moment_z")


def _require_mujoco():
    if mujoco is None:
        raise ImportError("cablequad.referees.mujoco_chain needs MuJoCo: pip install 'cablequad[mujoco]'")


def _num(x) -> str:
    """Shortest round-trip decimal of a float (no precision lost in the XML)."""
    return repr(float(x))


def _vec(a) -> str:
    return " ".join(_num(v) for v in np.ravel(a))


def link_name(i: int) -> str:
    """Name of the body of link ``i`` (0-based) in the MJCF."""
    return f"link{i + 1}"


def ball_name(i: int) -> str:
    """Name of the ball joint of link ``i`` (0-based) in the MJCF."""
    return f"ball{i + 1}"


def point_inertias(params: Params) -> np.ndarray:
    """Isotropic inertia (kg m^2) of each point mass: ``max(ratio * I_sub_i, floor)`` (see POINT_INERTIA_RATIO).

    ``I_sub_i = sum_{a>=i} m_a (l_i + ... + l_a)^2`` is the inertia of the straight subtree below joint i about that
    joint, the scale of the entries of MuJoCo's mass matrix in link i's rows.
    """
    m, l = params.link_masses, params.link_lengths
    sub = np.array([np.sum(m[i:] * np.cumsum(l[i:]) ** 2) for i in range(params.n)])
    return np.maximum(POINT_INERTIA_RATIO * sub, POINT_INERTIA_FLOOR)


def build_mjcf(params: Params, *, timestep: float, integrator: str = "RK4") -> str:
    """MJCF text of the quadrotor and its n-link cable (frames and choices in the module docstring).

    Parameters
    ----------
    params : Params
        The model (:class:`cablequad.Params`), n links.
    timestep : float
        MuJoCo's step, s.
    integrator : str, optional
        MuJoCo's integrator (``"RK4"``, ``"Euler"``, ``"implicit"``, ``"implicitfast"``).

    Returns
    -------
    str
        The MJCF document.
    """
    J = np.asarray(params.inertia, dtype=float)
    full = [J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2]]
    eps = point_inertias(params)
    lines = [
        '<mujoco model="cablequad_chain">',
        '  <compiler angle="radian" inertiafromgeom="false" alignfree="false" boundmass="0" boundinertia="0"/>',
        f'  <option timestep="{_num(timestep)}" integrator="{integrator}" gravity="0 0 {_num(params.gravity)}"'
        ' density="0" viscosity="0" wind="0 0 0">',
        '    <flag contact="disable" constraint="disable" clampctrl="disable" sleep="disable"/>',
        '  </option>',
        '  <worldbody>',
        f'    <body name="{_QUAD}" pos="0 0 0">',
        f'      <freejoint name="{_FREE}" align="false"/>',
        f'      <inertial pos="0 0 0" mass="{_num(params.mass)}" fullinertia="{_vec(full)}"/>',
        f'      <site name="{_SITE}" pos="0 0 0"/>',
    ]
    indent = "      "
    for i in range(params.n):
        li, mi, e = params.link_lengths[i], params.link_masses[i], eps[i]
        lines += [
            f'{indent}<body name="{link_name(i)}" pos="0 0 {_num(li)}">',
            f'{indent}  <joint name="{ball_name(i)}" type="ball" pos="0 0 {_num(-li)}" damping="0" armature="0"'
            ' stiffness="0" frictionloss="0"/>',
            f'{indent}  <inertial pos="0 0 0" mass="{_num(mi)}" diaginertia="{_num(e)} {_num(e)} {_num(e)}"/>',
        ]
        indent += "  "
    for _ in range(params.n):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ["    </body>", "  </worldbody>", "  <actuator>"]
    gears = ("0 0 -1 0 0 0", "0 0 0 1 0 0", "0 0 0 0 1 0", "0 0 0 0 0 1")
    for name, gear in zip(_ACTUATORS, gears):
        lines.append(
            f'    <general name="{name}" site="{_SITE}" gear="{gear}" dyntype="none" gaintype="fixed"'
            ' gainprm="1 0 0" biastype="none" biasprm="0 0 0" ctrllimited="false" forcelimited="false"'
            ' actlimited="false"/>'
        )
    lines += ["  </actuator>", "</mujoco>", ""]
    return "\n".join(lines)


# ---- quaternions, w x y z (MuJoCo's convention) -------------------------------------------------------------------

def quat_to_mat(qt) -> np.ndarray:
    """Rotation matrix of the unit quaternion ``(w, x, y, z)`` (normalized first)."""
    w, x, y, z = np.asarray(qt, dtype=float) / np.linalg.norm(qt)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def mat_to_quat(R) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)``, ``w >= 0``, of a rotation matrix (Shepperd's method, no cancellation)."""
    R = np.asarray(R, dtype=float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    k = int(np.argmax([tr, R[0, 0], R[1, 1], R[2, 2]]))
    if k == 0:
        s = 2.0 * np.sqrt(1.0 + tr)
        qt = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif k == 1:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        qt = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif k == 2:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        qt = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        qt = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    out = np.array(qt)
    if out[0] < 0:
        out = -out
    return out / np.linalg.norm(out)


def z_to_vec_quat(d) -> np.ndarray:
    """Minimal-arc quaternion rotating +z onto the direction ``d`` (about ``e3 x d``); pi about x if d = -z."""
    d = np.asarray(d, dtype=float) / np.linalg.norm(d)
    # The half-way form normalize([1 + e3.d, e3 x d]); 1 + d_z evaluated without cancellation when d_z < 0.
    one_plus = 1.0 + d[2] if d[2] >= 0 else (d[0] * d[0] + d[1] * d[1]) / (1.0 - d[2])
    qt = np.array([one_plus, -d[1], d[0], 0.0])
    nrm = np.linalg.norm(qt)
    if nrm == 0.0:
        return np.array([0.0, 1.0, 0.0, 0.0])
    return qt / nrm


# ---- state conversion --------------------------------------------------------------------------------------------

def _addresses(model, n: int):
    """(qpos, qvel) addresses of the free joint and of each ball joint."""
    free = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, _FREE)
    balls = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ball_name(i)) for i in range(n)]
    if free < 0 or min(balls, default=0) < 0:
        raise ValueError("model is not a cablequad chain of this length (see build_mjcf)")
    qa = [int(model.jnt_qposadr[free])] + [int(model.jnt_qposadr[j]) for j in balls]
    va = [int(model.jnt_dofadr[free])] + [int(model.jnt_dofadr[j]) for j in balls]
    return qa, va


def state_to_mujoco(model, data, state: State) -> None:
    """Write our ``state`` into ``data.qpos``/``data.qvel`` (conventions in the module docstring).

    Link bodies get the minimal-arc rotation relative to their parent and zero spin about their own axis.
    Only ``qpos``/``qvel`` are written; call ``mujoco.mj_forward`` (or step) before reading derived quantities.

    Parameters
    ----------
    model : mujoco.MjModel
        A model from :func:`make_model`.
    data : mujoco.MjData
        Its data; ``qpos`` and ``qvel`` are written.
    state : State
        Our state (inertial frame, e3 down; ``Omega`` in the body frame).
    """
    _require_mujoco()
    n = state.n
    qa, va = _addresses(model, n)
    qpos, qvel = data.qpos, data.qvel
    qpos[qa[0]:qa[0] + 3] = state.x
    qt = mat_to_quat(state.R)
    qpos[qa[0] + 3:qa[0] + 7] = qt
    qvel[va[0]:va[0] + 3] = state.v
    qvel[va[0] + 3:va[0] + 6] = state.Omega
    R_parent = quat_to_mat(qt)  # the parent frame exactly as MuJoCo will rebuild it from qpos
    w_parent = R_parent @ state.Omega  # world-frame angular velocity of the parent body
    for i in range(n):
        rel = z_to_vec_quat(R_parent.T @ state.q[i])
        R_i = R_parent @ quat_to_mat(rel)
        axis = R_i[:, 2]
        w_i = state.omega[i] - np.dot(state.omega[i], axis) * axis  # zero spin about the link axis
        qpos[qa[i + 1]:qa[i + 1] + 4] = rel
        qvel[va[i + 1]:va[i + 1] + 3] = R_i.T @ (w_i - w_parent)
        R_parent, w_parent = R_i, w_i


def mujoco_to_state(model, data, n: int) -> State:
    """Read our :class:`State` back from ``data.qpos``/``data.qvel`` (quaternions normalized, spin projected out).

    Parameters
    ----------
    model : mujoco.MjModel
        The model of ``data`` (from :func:`make_model`), n links.
    data : mujoco.MjData
        Its data; ``qpos`` and ``qvel`` are read.
    n : int
        Number of links.

    Returns
    -------
    State
        The state in our conventions.
    """
    _require_mujoco()
    qa, va = _addresses(model, n)
    qpos, qvel = np.asarray(data.qpos), np.asarray(data.qvel)
    x = qpos[qa[0]:qa[0] + 3].copy()
    R = quat_to_mat(qpos[qa[0] + 3:qa[0] + 7])
    v = qvel[va[0]:va[0] + 3].copy()
    Omega = qvel[va[0] + 3:va[0] + 6].copy()
    R_parent, w_parent = R, R @ Omega
    q = np.empty((n, 3))
    omega = np.empty((n, 3))
    for i in range(n):
        R_i = R_parent @ quat_to_mat(qpos[qa[i + 1]:qa[i + 1] + 4])
        w_i = w_parent + R_i @ qvel[va[i + 1]:va[i + 1] + 3]
        q[i] = R_i[:, 2]
        omega[i] = w_i - np.dot(w_i, q[i]) * q[i]  # tangent part: the only part that moves q_i
        R_parent, w_parent = R_i, w_i
    return State(x=x, v=v, R=R, Omega=Omega, q=q, omega=omega)


# ---- simulation --------------------------------------------------------------------------------------------------

def make_model(params: Params, *, timestep: float, integrator: str = "RK4"):
    """Compile :func:`build_mjcf` and return ``(model, data)``.

    Parameters
    ----------
    params : Params
        The model to build.
    timestep, integrator
        As for :func:`build_mjcf`.

    Returns
    -------
    model : mujoco.MjModel
        The compiled model.
    data : mujoco.MjData
        Its data, at the model's reference configuration.
    """
    _require_mujoco()
    model = mujoco.MjModel.from_xml_string(build_mjcf(params, timestep=timestep, integrator=integrator))
    return model, mujoco.MjData(model)


def set_inputs(model, data, params: Params, thrust: float, moment) -> None:
    """Constant thrust ``f`` and body moment ``M`` (plus the disturbances of ``params``) on ``data``.

    Parameters
    ----------
    model : mujoco.MjModel
        The model, for the actuator and body ids.
    data : mujoco.MjData
        Its data; ``ctrl`` and ``xfrc_applied`` are written.
    params : Params
        Supplies the disturbances ``Delta_x`` (N, inertial frame) and ``Delta_R`` (N m, body frame).
    thrust : float
        Thrust magnitude ``f``, N, along ``-R e3``.
    moment : array_like, shape (3,)
        Body moment ``M``, N m, body frame.
    """
    _require_mujoco()
    ctrl = np.empty(4)
    ctrl[0] = float(thrust)
    ctrl[1:] = np.asarray(moment, dtype=float).reshape(3) + params.moment_disturbance  # Delta_R enters like M
    for name, u in zip(_ACTUATORS, ctrl):
        data.ctrl[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)] = u
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, _QUAD)
    data.xfrc_applied[:] = 0.0
    data.xfrc_applied[body, 0:3] = params.force_disturbance  # world-frame force at the quadrotor's mass centre


def _count(total: float, unit: float, what: str) -> int:
    k = int(round(total / unit))
    # Integer step counts are required; 1e-9 relative absorbs the decimal representation of e.g. 1e-3 / 1e-4.
    if k < 1 or abs(k * unit - total) > 1e-9 * max(abs(total), abs(unit)):
        raise ValueError(f"{what} must be a positive integer multiple ({total} / {unit})")
    return k


def _drag_callback(model, params: Params, wind, bodies):
    """The control callback that applies the drag forces of ``params`` in the wind ``wind(t)`` at each stage."""
    quad = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, _QUAD)
    ids = [quad, *bodies]
    res = np.zeros(6)
    vel = np.empty((len(ids), 3))

    def apply(m, d):
        for k, b in enumerate(ids):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, b, res, 0)  # [angular, linear], world
            vel[k] = res[3:]
        w = params.wind.mean if wind is None else np.asarray(wind(d.time), dtype=float)
        F = drag_forces(d.xmat[quad].reshape(3, 3), vel, w, params.vehicle_drag, params.cable_drag)
        d.xfrc_applied[quad, 0:3] = params.force_disturbance + F[0]
        d.xfrc_applied[bodies, 0:3] = F[1:]

    return apply


def simulate_mujoco(params: Params, initial: State, thrust: float, moment, duration: float, step: float,
                    output_interval: float, *, integrator: str = "RK4", wind=None) -> dict:
    """Open-loop MuJoCo run of the chain under constant ``(thrust, moment)``, with drag when ``params`` has it.

    Returns a dict of arrays sampled at ``t = 0, output_interval, ..., duration`` (``N`` samples):
    ``t (N,)``, ``x, v, Omega (N, 3)``, ``R (N, 3, 3)``, ``q, omega (N, n, 3)``, and ``positions (N, n, 3)``, the
    mass points ``x_i`` as MuJoCo places them (``xpos`` of the link bodies). ``output_interval`` must be an integer
    multiple of ``step`` and ``duration`` of ``output_interval``.

    Parameters
    ----------
    params : Params
        The model (:class:`cablequad.Params`), n links, with its disturbances.
    initial : State
        Initial state, n links.
    thrust : float
        Thrust magnitude ``f``, N, along ``-R e3``.
    moment : array_like, shape (3,)
        Body moment ``M``, N m, body frame.
    duration : float
        Length of the run, s.
    step : float
        MuJoCo's step, s.
    output_interval : float
        Sampling interval of the result, s.
    integrator : str, optional
        MuJoCo's integrator (see :func:`build_mjcf`).
    wind : callable, optional
        ``wind(t) -> (3,)``, the wind (m/s, inertial, the same at every body) at time ``t`` (s), for the drag
        forces; default ``params.wind.mean``. Unused without drag.

    Returns
    -------
    dict
        The sampled arrays described above (SI units, inertial frame; ``Omega`` in the body frame).

    Raises
    ------
    ValueError
        If ``initial`` and ``params`` have different numbers of links, or the times are not integer multiples.
    """
    _require_mujoco()
    if initial.n != params.n:
        raise ValueError(f"initial state has {initial.n} links, params {params.n}")
    per_sample = _count(output_interval, step, "output_interval / step")
    samples = _count(duration, output_interval, "duration / output_interval")
    model, data = make_model(params, timestep=step, integrator=integrator)
    state_to_mujoco(model, data, initial)
    set_inputs(model, data, params, thrust, moment)
    n = params.n
    bodies = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, link_name(i)) for i in range(n)]
    N = samples + 1
    out = {"t": np.arange(N) * (per_sample * step), "x": np.empty((N, 3)), "v": np.empty((N, 3)),
           "R": np.empty((N, 3, 3)), "Omega": np.empty((N, 3)), "q": np.empty((N, n, 3)),
           "omega": np.empty((N, n, 3)), "positions": np.empty((N, n, 3))}
    if params.has_drag:
        mujoco.set_mjcb_control(_drag_callback(model, params, wind, bodies))
    try:
        for k in range(N):
            if k:
                mujoco.mj_step(model, data, nstep=per_sample)
            mujoco.mj_kinematics(model, data)  # xpos of the current qpos (mj_step leaves the pre-step kinematics)
            s = mujoco_to_state(model, data, n)
            for key in ("x", "v", "R", "Omega", "q", "omega"):
                out[key][k] = getattr(s, key)
            out["positions"][k] = data.xpos[bodies]
    finally:
        if params.has_drag:
            mujoco.set_mjcb_control(None)
    return out
