"""The model of Prop. 1: dense rows vs O(n) tensions, hover equilibrium, momentum and energy identities."""

import numpy as np
import pytest

from cablequad.model.dynamics import (
    accelerations,
    accelerations_dense,
    kinetic_energy,
    kinetic_energy_inertia_form,
    linear_momentum,
    mass_positions,
    mass_velocities,
    system_matrix,
)
from cablequad.model.params import Params
from cablequad.model.state import State
from conftest import paper_params, random_params, random_state

E3 = np.array([0.0, 0.0, 1.0])


@pytest.mark.parametrize("n", [1, 2, 5, 20, 100])
def test_dense_paper_rows_and_on_tension_recursion_agree_to_roundoff(n, rng):
    for _ in range(5):
        p = random_params(n, rng)
        s = random_state(n, rng)
        u = (rng.uniform(0, 20), rng.normal(size=3) * 0.1)
        fast = accelerations(0.0, s, u, p)
        dense = accelerations_dense(0.0, s, u, p)
        # Round-off of the dense solve grows with its condition number; allow 100 eps per unit of it.
        tol = 100 * np.finfo(float).eps * np.linalg.cond(system_matrix(s, p))
        for a, b in zip(fast, dense):
            assert np.max(np.abs(a - b)) <= tol * max(1.0, np.max(np.abs(b)))


def test_hover_equilibrium_is_exact():
    p = paper_params(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))
    s = State.hanging(p.n, x=[0.3, -0.2, 1.0])
    for accel in (accelerations, accelerations_dense):
        xdd, Wd, wd = accel(0.0, s, (p.M00 * p.gravity, np.zeros(3)), p)
        # Exact cancellation: M00 g e3 - f e3 with f = M00 g leaves at most one rounding of g.
        assert np.max(np.abs(xdd)) <= 4 * np.finfo(float).eps * p.gravity
        assert np.max(np.abs(Wd)) == 0.0 and np.max(np.abs(wd)) <= 4 * np.finfo(float).eps * p.gravity


def test_total_momentum_changes_by_the_external_force(rng):
    # d/dt (m v + sum m_i v_i) = -f R e3 + Delta_x + M00 g e3 (Newton for the whole system): a check of the
    # accelerations that neither evaluation uses directly.
    for n in (1, 3, 7):
        p = random_params(n, rng)
        s = random_state(n, rng)
        f, M = 8.0, np.array([0.01, -0.02, 0.005])
        xdd, _, wd = accelerations(0.0, s, (f, M), p)
        # ddx_i = ddx + sum_{a<=i} l_a (domega_a x q_a + omega_a x (omega_a x q_a))
        qdd = np.cross(wd, s.q) + np.cross(s.omega, np.cross(s.omega, s.q))
        ai = xdd + np.cumsum(p.link_lengths[:, None] * qdd, axis=0)
        dP = p.mass * xdd + p.link_masses @ ai
        F = -f * s.R[:, 2] + p.force_disturbance + p.M00 * p.gravity * E3
        assert np.allclose(dP, F, atol=1e-12 * np.max(np.abs(F)))  # rounding on O(|F|) sums


def test_link_accelerations_are_tangent(rng):
    p = random_params(6, rng)
    s = random_state(6, rng)
    _, _, wd = accelerations(0.0, s, (5.0, np.zeros(3)), p)
    assert np.max(np.abs(np.sum(wd * s.q, axis=1))) < 1e-12 * np.max(np.abs(wd))  # rounding only


def test_kinetic_energy_from_inertia_coefficients_equals_sum_over_masses(rng):
    # eqn:KE with M00, M0i, Mij (eqn:Mij) against 1/2 sum m |v|^2 mass by mass (eqn:TQ, eqn:TL).
    for n in (1, 4, 9):
        p = random_params(n, rng)
        s = random_state(n, rng)
        assert kinetic_energy_inertia_form(s, p) == pytest.approx(kinetic_energy(s, p), rel=1e-13)


def test_mass_positions_and_velocities_follow_the_chain():
    p = Params(mass=1.0, inertia=[1, 1, 1], link_masses=[0.1, 0.2], link_lengths=[0.5, 0.25])
    q = np.array([[1.0, 0, 0], [0, 0, 1.0]])
    w = np.array([[0, 0, 2.0], [0, 0, 0]])  # link 1 turning about e3
    s = State(x=[1, 2, 3], v=[0, 0, 0], R=np.eye(3), Omega=[0, 0, 0], q=q, omega=w)
    assert np.allclose(mass_positions(s, p), [[1.5, 2, 3], [1.5, 2, 3.25]])
    assert np.allclose(mass_velocities(s, p), [[0, 1.0, 0], [0, 1.0, 0]])
    assert np.allclose(linear_momentum(s, p), [0, 0.3, 0])


def test_inertia_coefficients_match_definitions():
    p = Params(mass=2.0, inertia=[1, 1, 1], link_masses=[1.0, 2.0, 3.0], link_lengths=[1.0, 0.5, 2.0])
    assert p.M00 == 8.0
    assert np.allclose(p.M0, [6.0 * 1.0, 5.0 * 0.5, 3.0 * 2.0])
    assert p.Mlinks[0, 2] == pytest.approx(3.0 * 1.0 * 2.0)
    assert p.Mlinks[1, 1] == pytest.approx(5.0 * 0.25)
    assert np.allclose(p.Mlinks, p.Mlinks.T)
