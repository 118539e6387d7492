"""MuJoCo as the independent referee: the same chain in MuJoCo and in cablequad must move the same way.

MuJoCo builds its own equations from a description of bodies, ball joints and actuators
(:mod:`cablequad.referees.mujoco_chain`); nothing of our Prop. 1 goes into it. The first tests pin down the
conventions the converters rely on (quaternion order, frames of the free- and ball-joint velocities, actuator
frames) against MuJoCo's own kinematics; the last ones run both engines for 1 s at h = 1e-4.
"""

import numpy as np
import pytest

from conftest import curved_cable, paper_params, random_params, random_state

mujoco = pytest.importorskip("mujoco", minversion="4.0",
                             reason="MuJoCo >= 4.0 (fourth-order RK4 on ball/free joints) is the referee: "
                                    "pip install 'cablequad[mujoco]'")

import cablequad.referees.mujoco_chain as mc  # noqa: E402
from cablequad.model.geometry import so3_exp  # noqa: E402
from cablequad.model.params import Params  # noqa: E402
from cablequad.model.state import State  # noqa: E402
from cablequad.simulation.loop import simulate_open_loop  # noqa: E402

# Exact floating-point conversions (a handful of products and one normalization per link) stay within this; 1e-12
# still leaves three orders of magnitude above round-off for chains of up to ~10 links.
ROUNDTRIP_TOL = 1e-12


def mass_points(params, x, q):
    """``x_i = x + sum_{a<=i} l_a q_a`` (eqn ``posvec33``) for arrays ``x (..., 3)``, ``q (..., n, 3)``."""
    return x[..., None, :] + np.cumsum(params.link_lengths[:, None] * q, axis=-2)


def body_id(model, name):
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


def xbody_velocity(model, data, body, local):
    """MuJoCo's 6D velocity ``[angular, linear]`` of a body frame at its origin (world or body orientation)."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_XBODY, body, res, int(local))
    return res[:3], res[3:]


def conversion_states(rng):
    """Random states for n = 1, 3, 8 with full inertia, plus cables folded back on the parent's axis."""
    out = []
    for n in (1, 3, 8):
        out.append((random_params(n, rng), random_state(n, rng, spin=3.0)))
    p = random_params(3, rng)
    s = random_state(3, rng)
    q = np.array([-s.R[:, 2], s.R[:, 2], s.R[:, 2]])  # link 1 straight up along the body axis, link 2 folded back
    w = rng.normal(size=(3, 3))
    w -= np.sum(w * q, axis=1)[:, None] * q
    out.append((p, State(x=s.x, v=s.v, R=s.R, Omega=s.Omega, q=q, omega=w)))
    return out


# ---- the model is what we say it is ----------------------------------------------------------------------------

def test_mjcf_describes_the_chain():
    rng = np.random.default_rng(7)
    p = random_params(4, rng)
    model, _ = mc.make_model(p, timestep=1e-4)
    n = p.n
    assert (model.nq, model.nv, model.nu) == (7 + 4 * n, 6 + 3 * n, 4)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    assert model.opt.timestep == 1e-4
    np.testing.assert_array_equal(model.opt.gravity, [0.0, 0.0, p.gravity])  # e3 down: MuJoCo's frame is ours
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
    quad = body_id(model, "quad")
    assert model.body_mass[quad] == p.mass
    # fullinertia is stored as principal moments in a rotated inertial frame: rebuild J in the body frame.
    Ri = np.zeros(9)
    mujoco.mju_quat2Mat(Ri, model.body_iquat[quad])
    Ri = Ri.reshape(3, 3)
    # Eigen-decomposition and re-assembly in MuJoCo's compiler: relative round-off ~1e-15 on entries ~1e-2.
    np.testing.assert_allclose(Ri @ np.diag(model.body_inertia[quad]) @ Ri.T, p.inertia, rtol=0, atol=1e-16)
    assert np.abs(p.inertia - np.diag(np.diag(p.inertia))).max() > 1e-6  # the check above saw a non-diagonal J
    eps = mc.point_inertias(p)
    for i in range(n):
        b = body_id(model, mc.link_name(i))
        assert model.body_mass[b] == p.link_masses[i]
        np.testing.assert_array_equal(model.body_inertia[b], [eps[i]] * 3)
        np.testing.assert_array_equal(model.body_ipos[b], 0.0)  # the body origin is the mass point
        assert 1e-15 < eps[i] < 1e-9 * p.link_masses[i] * p.link_lengths[i] ** 2  # negligible next to m_i l_i^2
    np.testing.assert_array_equal(model.dof_damping, 0.0)
    np.testing.assert_array_equal(model.dof_armature, 0.0)
    np.testing.assert_array_equal(model.dof_frictionloss, 0.0)
    np.testing.assert_array_equal(model.actuator_gainprm[:, 0], 1.0)
    np.testing.assert_array_equal(model.actuator_biasprm, 0.0)
    assert not model.actuator_ctrllimited.any() and not model.actuator_forcelimited.any()
    assert (model.actuator_dyntype == mujoco.mjtDyn.mjDYN_NONE).all()
    assert "fullinertia" in mc.build_mjcf(p, timestep=1e-4)


# ---- conventions, checked against MuJoCo's own kinematics --------------------------------------------------------

def test_state_conversion_round_trips(rng):
    for p, s in conversion_states(rng):
        model, data = mc.make_model(p, timestep=1e-4)
        mc.state_to_mujoco(model, data, s)
        back = mc.mujoco_to_state(model, data, p.n)
        for name in ("x", "v", "R", "Omega", "q", "omega"):
            np.testing.assert_allclose(getattr(back, name), getattr(s, name), rtol=0, atol=ROUNDTRIP_TOL,
                                       err_msg=f"{name}, n={p.n}")


def test_mujoco_places_bodies_where_our_state_says(rng):
    """MuJoCo's forward kinematics (w-x-y-z quaternions, ball joints relative to the parent) gives our geometry."""
    for p, s in conversion_states(rng):
        model, data = mc.make_model(p, timestep=1e-4)
        mc.state_to_mujoco(model, data, s)
        mujoco.mj_kinematics(model, data)
        quad = body_id(model, "quad")
        np.testing.assert_allclose(data.xpos[quad], s.x, rtol=0, atol=ROUNDTRIP_TOL)
        np.testing.assert_allclose(data.xmat[quad].reshape(3, 3), s.R, rtol=0, atol=ROUNDTRIP_TOL)
        pts = mass_points(p, s.x, s.q)
        for i in range(p.n):
            b = body_id(model, mc.link_name(i))
            np.testing.assert_allclose(data.xpos[b], pts[i], rtol=0, atol=ROUNDTRIP_TOL, err_msg=f"x_{i + 1}")
            np.testing.assert_allclose(data.xipos[b], pts[i], rtol=0, atol=ROUNDTRIP_TOL)
            np.testing.assert_allclose(data.xmat[b].reshape(3, 3)[:, 2], s.q[i], rtol=0, atol=ROUNDTRIP_TOL)


def test_mujoco_velocities_match_our_state(rng):
    """Free joint: qvel[0:3] world linear velocity, qvel[3:6] body-frame angular velocity; ball joints: relative
    angular velocity in the child frame. Checked through MuJoCo's own body velocities (``cvel``)."""
    for p, s in conversion_states(rng):
        model, data = mc.make_model(p, timestep=1e-4)
        mc.state_to_mujoco(model, data, s)
        mujoco.mj_forward(model, data)
        quad = body_id(model, "quad")
        w_world, v_world = xbody_velocity(model, data, quad, local=False)
        w_local, _ = xbody_velocity(model, data, quad, local=True)
        np.testing.assert_allclose(v_world, s.v, rtol=0, atol=ROUNDTRIP_TOL)
        np.testing.assert_allclose(w_world, s.R @ s.Omega, rtol=0, atol=ROUNDTRIP_TOL)
        np.testing.assert_allclose(w_local, s.Omega, rtol=0, atol=ROUNDTRIP_TOL)
        # Mass-point velocities dx_i/dt = v + sum_{a<=i} l_a omega_a x q_a (eqn qidot), and zero spin of each link.
        vel = s.v + np.cumsum(p.link_lengths[:, None] * np.cross(s.omega, s.q), axis=0)
        for i in range(p.n):
            w, v = xbody_velocity(model, data, body_id(model, mc.link_name(i)), local=False)
            np.testing.assert_allclose(v, vel[i], rtol=0, atol=ROUNDTRIP_TOL, err_msg=f"dx_{i + 1}/dt")
            np.testing.assert_allclose(w, s.omega[i], rtol=0, atol=ROUNDTRIP_TOL, err_msg=f"omega_{i + 1}")


def test_actuators_and_disturbances_act_as_in_the_paper(rng):
    """Thrust -f R e3 (inertial) and moment M + Delta_R (body) on the free joint; Delta_x on the quadrotor."""
    p = random_params(2, rng)
    s = random_state(2, rng)
    f, M = 7.3, np.array([0.02, -0.01, 0.005])
    model, data = mc.make_model(p, timestep=1e-4)
    mc.state_to_mujoco(model, data, s)
    mc.set_inputs(model, data, p, f, M)
    mujoco.mj_forward(model, data)
    # The free joint's translational dofs are world-frame forces, its rotational dofs body-frame torques; 1e-13 N is
    # round-off of MuJoCo's site Jacobian (one rotation of a ~10 N force).
    np.testing.assert_allclose(data.qfrc_actuator[0:3], -f * s.R[:, 2], rtol=0, atol=1e-13)
    np.testing.assert_allclose(data.qfrc_actuator[3:6], M + p.moment_disturbance, rtol=0, atol=1e-13)
    np.testing.assert_array_equal(data.qfrc_actuator[6:], 0.0)
    np.testing.assert_array_equal(data.xfrc_applied[body_id(model, "quad"), :3], p.force_disturbance)


# ---- the crosscheck ------------------------------------------------------------------------------------------------

def pendulum_case():
    p = Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.2], link_lengths=[0.5])
    q = np.array([[0.3, -0.2, 1.0]]) / np.linalg.norm([0.3, -0.2, 1.0])
    w = np.array([[0.5, 1.0, -0.3]])
    w -= (w @ q[0])[:, None] * q
    s = State(x=[0.1, -0.2, -1.0], v=[0.3, 0.1, -0.2], R=so3_exp(np.array([0.1, -0.05, 0.2])),
              Omega=[0.2, -0.1, 0.3], q=q, omega=w)
    return p, s, 1.05 * p.hover_thrust, np.array([1e-3, -2e-3, 5e-4])


def paper_case():
    p = paper_params()  # m = 0.5, J = diag(0.557, 0.557, 1.05)e-2, five 0.1 kg / 0.1 m links, paper's disturbances
    s = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=curved_cable(5, 0.1, 0.7),
              omega=np.zeros((5, 3)))
    return p, s, 9.81, np.array([1e-3, -1e-3, 2e-4])


def random_case():
    rng = np.random.default_rng(20140108)
    p = random_params(8, rng)  # unequal masses and lengths, non-diagonal J, random disturbances
    s = random_state(8, rng, spin=3.0)  # spinning quadrotor, whipping cable
    return p, s, 1.1 * p.hover_thrust, np.array([2e-3, -1e-3, 3e-3])


CASES = {"n1-pendulum": pendulum_case, "n5-paper": paper_case, "n8-random": random_case}
DURATION, STEP, OUTPUT = 1.0, 1e-4, 1e-3

# Both engines are 4th-order at h = 1e-4 (step errors ~1e-12 m here); what is left is MuJoCo's point-mass sphere
# (model error ~1e-12 relative) and round-off in its near-null spin modes: measured 5e-13 / 3e-12 / ~1e-8 m for the
# three cases (see mujoco_chain.POINT_INERTIA_RATIO). 1e-6 m is the agreement the referee must certify.
AGREEMENT_M = 1e-6


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name, case in CASES.items():
        p, s, f, M = case()
        # the whipping cable of n8-random pushes at times: the referee's rigid ball joints push as well
        ours = simulate_open_loop(p, s, f, M, DURATION, STEP, OUTPUT, integrator="rkmk4", on_slack="continue")
        ref = mc.simulate_mujoco(p, s, f, M, DURATION, STEP, OUTPUT)
        out[name] = (p, s, f, M, ours, ref)
    return out


@pytest.mark.parametrize("name", list(CASES))
def test_same_chain_same_motion_in_mujoco(runs, name):
    p, s, f, M, ours, ref = runs[name]
    np.testing.assert_allclose(ref["t"], ours.t, rtol=0, atol=1e-12)  # same sample times k * 1e-3 (round-off only)
    assert ours.x.shape == ref["x"].shape and ours.q.shape == ref["q"].shape == (ours.t.size, p.n, 3)
    pts_ours = mass_points(p, ours.x, ours.q)
    # The motion is not trivial: the cable changes shape by decimetres, so 1e-6 m agreement is a real test.
    assert np.abs(pts_ours - pts_ours[0]).max() > 0.1
    np.testing.assert_allclose(ref["x"], ours.x, rtol=0, atol=AGREEMENT_M, err_msg="quadrotor position")
    np.testing.assert_allclose(ref["positions"], pts_ours, rtol=0, atol=AGREEMENT_M, err_msg="mass points")
    # Directions are dimensionless; the same 1e-6 bound (cable links are 0.05-0.5 m, so 1e-6 m ~ 2e-6 to 2e-5 rad).
    np.testing.assert_allclose(ref["q"], ours.q, rtol=0, atol=AGREEMENT_M, err_msg="link directions")
    # R obeys eqn:Wdot alone (the cable hangs from the mass centre), the same rigid-body ODE in both engines; 1e-9
    # bounds the 4th-order step error of a body tumbling at <= 10 rad/s for 1 s at h = 1e-4 (measured 3e-14).
    np.testing.assert_allclose(ref["R"], ours.R, rtol=0, atol=1e-9)


def test_mujoco_positions_are_its_own_kinematics(runs):
    """The ``positions`` MuJoCo reports (xpos) are x + sum l_a q_a of the state it reports."""
    for p, *_, ref in runs.values():
        # Round-off of 1e4 quaternion products in MuJoCo's kinematics vs ours: far below the tested agreement.
        np.testing.assert_allclose(ref["positions"], mass_points(p, ref["x"], ref["q"]), rtol=0, atol=1e-12)


def test_crosscheck_is_discriminating(runs):
    """Leaving out a disturbance moves MuJoCo's cable far beyond the agreement bound: the bound has teeth."""
    p, s, f, M, ours, _ = runs["n5-paper"]
    ref = mc.simulate_mujoco(p.with_(force_disturbance=np.zeros(3)), s, f, M, DURATION, STEP, OUTPUT)
    # |Delta_x| = 0.02 N for 1 s on 1 kg moves the cable by ~7 mm: 1e3 x the bound is a conservative floor.
    assert np.abs(ref["positions"] - mass_points(p, ours.x, ours.q)).max() > 1e3 * AGREEMENT_M


# ---- wind and drag ------------------------------------------------------------------------------------------------

def gusty_case():
    """The paper's chain in a 5 m/s wind with Dryden gusts (short scale lengths: lively gusts within 1 s), drag on
    the quadrotor and on every mass, released swinging."""
    from cablequad.model.wind import Turbulence, Wind

    p = paper_params().with_(vehicle_drag=[0.1, 0.1, 0.2], cable_drag=[0.01, 0.01, 0.02, 0.02, 0.05],
                             wind=Wind(mean=[5.0, 0.0, 0.0], turbulence=Turbulence(
                                 sigma=[1.0, 1.0, 0.5], length_scale=[20.0, 20.0, 5.0], seed=1)))
    s = State(x=np.zeros(3), v=np.zeros(3), R=np.eye(3), Omega=np.zeros(3), q=curved_cable(5, 0.1, 0.7),
              omega=np.zeros((5, 3)))
    return p, s, 9.81, np.array([1e-3, -1e-3, 2e-4])


@pytest.fixture(scope="module")
def gusty_runs():
    from cablequad.model.dynamics.fast import pack_for_run, winds

    p, s, f, M = gusty_case()
    ours = simulate_open_loop(p, s, f, M, DURATION, STEP, OUTPUT, integrator="rkmk4")
    P = pack_for_run(p, STEP, round(DURATION / STEP))  # the run's own wind table (nodes at the RK4 stage times)
    ref = mc.simulate_mujoco(p, s, f, M, DURATION, STEP, OUTPUT, wind=lambda t: winds(P, p.n, [t])[0])
    still = mc.simulate_mujoco(p.without_drag(), s, f, M, DURATION, STEP, OUTPUT)
    return p, ours, ref, still


def test_same_chain_same_motion_in_mujoco_with_drag_in_gusts(gusty_runs):
    p, ours, ref, still = gusty_runs
    pts = mass_points(p, ours.x, ours.q)
    err = max(np.abs(ref["x"] - ours.x).max(), np.abs(ref["positions"] - pts).max())
    print(f"MuJoCo with the same drag forces in the same gusts: max position difference {err:.2e} m over 1 s")
    # Both engines evaluate the drag at each RK4 stage from the same nodes of the gust table (stage times on the
    # table's h/2 grid), so they integrate the same ODE with 4th-order RK4 at h = 1e-4: the 1e-6 m bound of the
    # drag-free cases holds (the gust's roughness enters both alike).
    np.testing.assert_allclose(ref["x"], ours.x, rtol=0, atol=AGREEMENT_M, err_msg="quadrotor position")
    np.testing.assert_allclose(ref["positions"], pts, rtol=0, atol=AGREEMENT_M, err_msg="mass points")
    np.testing.assert_allclose(ref["q"], ours.q, rtol=0, atol=AGREEMENT_M, err_msg="link directions")
    # and the drag matters: without it MuJoCo's chain ends far from ours
    assert np.abs(still["positions"] - pts).max() > 1e3 * AGREEMENT_M
