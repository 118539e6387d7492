"""``cablequad analyze``: the linear design and the checkable sufficient conditions of Prop. 3.

Through the real command line for the paper's example (paper gains in both link-gain structures), an LQR design
on an unequal chain, the c_2 bound against a hand computation, the text mode and bad input; and the condition
formulas of :mod:`cablequad.analysis.stability` on their own (property tests).
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from cablequad.analysis import stability as stab
from cablequad.errors import CablequadInputError
from cablequad.scenario import scenario_from_toml_text
from helpers import ROOT, cablequad, strict_json

# The paper's Sec. 5 example under the geometric controller (2 s: the transient that sets max|Omega_c| and max Psi
# is over by then, and the linear facts do not depend on the duration).
PAPER = """\
[vehicle]
mass = 0.5
inertia = [0.557e-2, 0.557e-2, 1.05e-2]
[cable]
link_masses = [0.1, 0.1, 0.1, 0.1, 0.1]
link_lengths = [0.1, 0.1, 0.1, 0.1, 0.1]
[environment]
gravity = 9.81
force_disturbance = [-0.0125, 0.0125, 0.01]
moment_disturbance = [0.03, -0.02, 0.01]
[initial]
position = [0.6, -0.7, 0.2]
link_directions = [
  [0.3090169943749474, 0.0, 0.9510565162951535],
  [0.5877852522924731, 0.0, 0.8090169943749475],
  [0.8090169943749475, 0.0, 0.5877852522924731],
  [0.9510565162951535, 0.0, 0.30901699437494745],
  [1.0, 0.0, 0.0],
]
[controller]
kind = "geometric"
gains = "paper"
gain_structure = "consistent"
k_x = 12.8
k_v = 4.22
k_q = [11.01, 6.67, 1.97, 0.41, 0.069]
k_omega = [0.93, 0.24, 0.032, 0.030, 0.025]
k_R = 0.65
k_Omega = 0.11
k_I = 1.5
c_2 = 0.7
k_z = 0.2
sigma = 0.3
lyapunov_Q = [1000.0, 1.0, 1.0, 1.0]
[simulation]
duration = 2.0
step = 1e-3
output_interval = 1e-2
"""

LQR3 = """\
[vehicle]
mass = 0.8
inertia = [0.6e-2, 0.7e-2, 1.2e-2]
[cable]
link_masses = [0.05, 0.1, 0.2]
link_lengths = [0.3, 0.15, 0.2]
[initial]
position = [0.3, -0.2, 0.1]
[controller]
kind = "geometric"
gains = "lqr"
[simulation]
duration = 1.0
"""

NAMES = ["hurwitz", "c2_bound", "W2_positive_definite", "disturbance_within_saturation", "W_positive_definite"]


def analyze_json(tmp_path, text, *extra, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    r = cablequad("analyze", p, "--json", *extra)
    assert r.returncode == 0, r.stderr
    return strict_json(r.stdout)


def cond(report, name):
    (c,) = [c for c in report["conditions"] if c["name"] == name]
    return c


def _replace(text, old, new):
    assert old in text, old
    return text.replace(old, new)


# ------------------------------------------------------------------------------------------------------------
# Through the command line
# ------------------------------------------------------------------------------------------------------------
def test_paper_example_is_controllable_hurwitz_and_W_fails_with_the_printed_constants(tmp_path):
    r = analyze_json(tmp_path, PAPER)
    assert r["controllable"] is True and r["pbh_margin"] > 1e-4
    # Eigenvalues of a well-conditioned 26 x 26 matrix: the abscissa is accurate far beyond 1e-3.
    assert r["spectral_abscissa"] == pytest.approx(-0.5052, rel=1e-3)
    lam = np.array(r["closed_loop_eigenvalues"])
    assert lam.shape == (26, 2) and lam[0, 0] == pytest.approx(r["spectral_abscissa"]) and np.all(lam[:, 0] < 0)
    assert r["lyapunov_P_condition"] > 1.0
    assert np.array(r["gains"]["Kx"]).shape == (3, 13) and r["gains"]["Kx"][0][0] == 12.8
    assert r["gains"]["k_R"] == 0.65 and r["gains"]["k_Omega"] == 0.11
    assert [c["name"] for c in r["conditions"]] == NAMES
    for c in r["conditions"]:
        assert {"name", "holds", "value", "bound", "meaning"} <= set(c) and c["meaning"]
    assert cond(r, "hurwitz")["holds"] is True and cond(r, "hurwitz")["bound"] == 0.0
    d = cond(r, "disturbance_within_saturation")
    assert d["holds"] is True and d["value"] == 0.0125 and d["bound"] == pytest.approx(0.06)
    # Omega_c measured along the scenario's own run.
    sim = r["simulation"]
    assert sim["termination"] == "completed" and sim["omega_c_max"] > 0 and 0 < sim["psi_max_observed"] < 1
    c2 = cond(r, "c2_bound")
    assert c2["holds"] is True and c2["value"] == 0.7 and "measured" in c2["meaning"]
    assert c2["details"]["B2"] == pytest.approx(0.0105 * sim["omega_c_max"])
    assert cond(r, "W2_positive_definite")["holds"] is True
    W = cond(r, "W_positive_definite")
    assert W["holds"] is False and W["value"] < 0 and W["bound"] == 0.0
    det = W["details"]
    assert det["psi1"] == sim["psi_max_observed"] and "observed" in W["meaning"]
    assert det["K_zm"] == pytest.approx(math.sqrt(3) * 13 * 0.2) and det["B1"] == pytest.approx(9.81)
    assert det["K_max"] == pytest.approx(12.8 * math.sqrt(39))
    # What W > 0 would need with these constants: Psi below ~1e-10.
    assert det["psi1_max"] < 1e-6


def test_printed_gain_structure_is_unstable_and_has_no_lyapunov_matrix(tmp_path):
    r = analyze_json(tmp_path, _replace(PAPER, 'gain_structure = "consistent"', 'gain_structure = "printed"'))
    assert r["controllable"] is True
    assert r["spectral_abscissa"] == pytest.approx(0.734, rel=1e-3)
    assert cond(r, "hurwitz")["holds"] is False
    assert r["lyapunov_P_condition"] is None
    W = cond(r, "W_positive_definite")
    assert W["holds"] is None and "Hurwitz" in W["meaning"]
    # No run (the controller's integral term needs P): the attitude conditions say why...
    assert cond(r, "c2_bound")["holds"] is None and "--omega-c-max" in cond(r, "c2_bound")["meaning"]
    # ...and are computed once a bound on |Omega_c| is given.
    r = analyze_json(tmp_path, _replace(PAPER, 'gain_structure = "consistent"', 'gain_structure = "printed"'),
                     "--omega-c-max", "4")
    assert cond(r, "c2_bound")["holds"] is True and cond(r, "W2_positive_definite")["holds"] is True
    assert cond(r, "W_positive_definite")["holds"] is None


def test_lqr_gains_on_an_unequal_three_link_chain_are_hurwitz(tmp_path):
    r = analyze_json(tmp_path, LQR3)
    assert r["n_links"] == 3 and r["gains"]["source"] == "lqr"
    assert r["controllable"] is True and cond(r, "hurwitz")["holds"] is True and r["spectral_abscissa"] < 0
    assert len(r["closed_loop_eigenvalues"]) == 18 and r["lyapunov_P_condition"] > 1.0
    assert np.array(r["gains"]["Kxd"]).shape == (3, 9)
    assert r["simulation"]["termination"] == "completed"
    assert cond(r, "W_positive_definite")["holds"] in (True, False)


def test_c2_bound_matches_a_hand_computation(tmp_path):
    # psi_max given and |Omega_c| given: nothing to simulate.
    text = _replace(PAPER, "sigma = 0.3", "sigma = 0.3\npsi_max = 0.3")
    r = analyze_json(tmp_path, text, "--omega-c-max", "5.0")
    assert "reason" in r["simulation"]
    # J = diag(0.557, 0.557, 1.05) 1e-2: lambda_m = 0.00557, lambda_M = 0.0105; 2J - tr(J) I =
    # diag(-1.05, -1.05, -0.064) 1e-2, so |.|_2 = 0.0105 and B_2 = 0.0105 * 5 = 0.0525.
    B2 = 0.0525
    first = math.sqrt(0.65 * 0.00557) / 0.0105                         # 5.7305
    den = 8 * 0.65 * 0.0105 + (0.11 + B2) ** 2                           # 0.0546 + 0.02640625
    w2_term = 4 * 0.65 * 0.11 / den                                      # 3.5306 (from W_2 as printed)
    printed = 4 * 0.11 / den                                             # 5.4317 (eqn:c2 as printed)
    c = cond(r, "c2_bound")
    assert c["details"]["B2"] == pytest.approx(B2, rel=1e-12)
    assert c["details"]["M21_term"] == pytest.approx(first, rel=1e-12)
    assert c["bound"] == pytest.approx(min(first, w2_term), rel=1e-12) == pytest.approx(3.5306, rel=1e-4)
    assert c["details"]["printed_bound"] == pytest.approx(min(first, printed), rel=1e-12)
    assert c["holds"] is True and c["value"] == 0.7 and "--omega-c-max" in c["meaning"]
    # W_2 by hand: [[0.455, -0.056875], [-0.056875, 0.0953]].
    a, b, d = 0.7 * 0.65, -0.35 * (0.11 + B2), 0.11 - 2 * 0.7 * 0.0105
    lmin = (a + d) / 2 - math.hypot((a - d) / 2, b)
    assert cond(r, "W2_positive_definite")["value"] == pytest.approx(lmin, rel=1e-12)
    W = cond(r, "W_positive_definite")
    assert W["details"]["psi1"] == 0.3 and W["details"]["alpha"] == pytest.approx(math.sqrt(0.3 * 1.7))
    assert W["holds"] is False and "psi_max" in W["meaning"]


def test_text_mode_prints_a_table_and_the_eigenvalues(tmp_path):
    p = tmp_path / "s.toml"
    p.write_text(_replace(PAPER, "sigma = 0.3", "sigma = 0.3\npsi_max = 0.3"))
    r = cablequad("analyze", p, "--omega-c-max", "5")
    assert r.returncode == 0, r.stderr
    out = r.stdout
    assert "condition" in out and "holds" in out and "bound" in out
    for name in NAMES:
        assert name in out
    assert "spectral abscissa -0.505211" in out and "+/-" in out and "controllable yes" in out


def test_open_loop_and_bad_flags_are_input_errors(tmp_path):
    r = cablequad("analyze", ROOT / "scenarios" / "paper_5link_open_loop.toml", "--json")
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.startswith("cablequad: scenario.controller.kind: analyze needs a controller with a linear design")
    assert "'open_loop'" in r.stderr and "Traceback" not in r.stderr
    p = tmp_path / "s.toml"
    p.write_text(PAPER)
    r = cablequad("analyze", p, "--omega-c-max", "-1")
    assert r.returncode == 2 and r.stderr.startswith("cablequad: --omega-c-max:")
    r = cablequad("analyze", p, "--omega-c-max", "fast")
    assert r.returncode == 2 and "--omega-c-max" in r.stderr and "Traceback" not in r.stderr
    r = cablequad("analyze", tmp_path / "missing.toml")
    assert r.returncode == 2 and r.stderr.startswith("cablequad: scenario: cannot read")


# ------------------------------------------------------------------------------------------------------------
# In process
# ------------------------------------------------------------------------------------------------------------
def test_linear_simplified_has_no_attitude_conditions():
    sc = scenario_from_toml_text(_replace(PAPER, 'kind = "geometric"', 'kind = "linear_simplified"'))
    r = stab.analyze(sc)
    assert r["spectral_abscissa"] == pytest.approx(-0.5052, rel=1e-3) and cond(r, "hurwitz")["holds"] is True
    for name in ("c2_bound", "W2_positive_definite", "W_positive_definite"):
        assert cond(r, name)["holds"] is None and "not computable" in cond(r, name)["meaning"]
    assert "linear_simplified" in r["simulation"]["reason"]


def test_a_run_that_stops_early_is_used_and_said_so():
    # Psi(0) = 0.196 rises to 0.1995 at t = 0.01 s: a bound of 0.197 stops the run within the first interval.
    sc = scenario_from_toml_text(_replace(PAPER, "sigma = 0.3", "sigma = 0.3\npsi_max = 0.197"))
    r = stab.analyze(sc)
    sim = r["simulation"]
    assert sim["termination"] == "controller_domain" and sim["t_end"] < 0.01 and sim["samples"] == 1
    assert sim["omega_c_max"] > 0
    assert "stopped early" in cond(r, "c2_bound")["meaning"] and cond(r, "c2_bound")["holds"] is True


def test_integral_off_leaves_the_saturation_condition_out():
    sc = scenario_from_toml_text(_replace(PAPER, "sigma = 0.3", "sigma = 0.3\nintegral = false\npsi_max = 0.3"))
    r = stab.analyze(sc, omega_c_max=4.0)
    d = cond(r, "disturbance_within_saturation")
    assert d["holds"] is None and "integral" in d["meaning"]
    assert cond(r, "W_positive_definite")["details"]["K_zm"] == 0.0


def test_analyze_refuses_open_loop_in_process():
    sc = scenario_from_toml_text(PAPER.split("[controller]")[0] + "[simulation]\nduration = 1.0\n")
    with pytest.raises(CablequadInputError, match=r"^scenario\.controller\.kind: .*got 'open_loop'"):
        stab.analyze(sc)


# ------------------------------------------------------------------------------------------------------------
# The formulas
# ------------------------------------------------------------------------------------------------------------
pos = st.floats(1e-3, 10.0)


@given(c2=st.floats(1e-3, 20.0), kR=pos, kW=pos, B2=st.floats(0.0, 5.0), lm=st.floats(1e-4, 0.1),
       ratio=st.floats(1.0, 5.0))
def test_W2_positive_definite_iff_c2_below_its_term_and_M21_iff_below_the_first(c2, kR, kW, B2, lm, ratio):
    lM = lm * ratio
    J = np.diag([lm, lM, 0.5 * (lm + lM)])
    b = stab.c2_bounds(J, kR, kW, B2)
    # Off the boundary (relative 1e-9) the strict inequalities decide definiteness.
    assume(abs(c2 - b["W2"]) > 1e-9 * b["W2"] and abs(c2 - b["M21"]) > 1e-9 * b["M21"])
    W2 = stab.W2_matrix(c2, kR, kW, B2, lM)
    assert (np.linalg.det(W2) > 0 and W2[0, 0] > 0) == (c2 < b["W2"])
    M21 = stab.M21_matrix(c2, kR, lm, lM)
    assert (np.linalg.det(M21) > 0 and M21[0, 0] > 0) == (c2 < b["M21"])
    assert b["bound"] == min(b["W2"], b["M21"])
    # eqn:c2 as printed differs from W_2 > 0 by the factor k_R of the second numerator.
    assert b["printed_second"] == pytest.approx(b["W2"] / kR, rel=1e-12)


def test_printed_eqn_c2_admits_a_c2_for_which_W2_is_indefinite():
    J = np.diag([0.557e-2, 0.557e-2, 1.05e-2])
    b = stab.c2_bounds(J, 0.65, 0.11, 0.5)
    c2 = 0.5 * (b["W2"] + b["printed_bound"])  # below the printed bound, above the W_2 one
    assert c2 < b["printed_bound"] and stab.lambda_min(stab.W2_matrix(c2, 0.65, 0.11, 0.5, 1.05e-2)) < 0


def test_d_gain_bounds_d_for_random_inertias_and_attitudes(rng):
    from cablequad.model.geometry import so3_exp
    for _ in range(50):
        A = rng.normal(size=(3, 3))
        J = A @ A.T + 0.1 * np.eye(3)
        v = rng.normal(size=3)
        d = (2 * J - np.trace(J) * np.eye(3)) @ so3_exp(rng.normal(size=3)).T @ so3_exp(rng.normal(size=3)) @ v
        assert np.linalg.norm(d) <= stab.d_gain(J) * np.linalg.norm(v) * (1 + 1e-12)


@given(n=st.integers(1, 8), sigma=st.floats(0.01, 2.0), seed=st.integers(0, 2 ** 32 - 1))
def test_sigma_K_zm_bounds_K_z_sat(n, sigma, seed):
    """``K_zm = sqrt(3)(2n+3)|K_z|_max`` as printed bounds ``|K_z sat_sigma(e)| / sigma`` (its sqrt is placed right)."""
    r = np.random.default_rng(seed)
    N = 2 * n + 3
    Kz = r.normal(size=(3, N))
    e = r.normal(size=N) * 3 * sigma
    bound = sigma * stab.K_zm_printed(stab.max_abs(Kz), n)
    assert np.linalg.norm(Kz @ np.clip(e, -sigma, sigma)) <= bound * (1 + 1e-12)
    # The worst case is attained: all entries equal, all components saturated.
    Kw = np.full((3, N), 0.7)
    assert np.linalg.norm(Kw @ np.full(N, sigma)) == pytest.approx(sigma * stab.K_zm_printed(0.7, n), rel=1e-12)
    assert stab.K_max_printed(Kz, 0.5 * Kz) == pytest.approx(stab.max_abs(Kz) * math.sqrt(3 * N))
    assert np.linalg.norm(Kz, 2) <= stab.K_max_printed(Kz, Kz) * (1 + 1e-12)


@given(th=st.floats(1e-100, math.pi / 2))
def test_alpha_is_the_sine_and_psi_from_alpha_inverts_it(th):
    psi = 2.0 * math.sin(th / 2) ** 2  # Psi = 1 - cos(theta) for a rotation by theta; |e_R| = sin(theta)
    assert stab.alpha(psi) == pytest.approx(math.sin(th), rel=1e-9, abs=1e-300)
    assert stab.psi_from_alpha(math.sin(th)) == pytest.approx(psi, rel=1e-9, abs=1e-300)


@given(lQ=st.floats(0.1, 10.0), c3=st.floats(0.1, 100.0), K=st.floats(0.1, 100.0), B1=st.floats(0.1, 20.0),
       lW2=st.floats(1e-3, 1.0), frac=st.floats(0.05, 0.95))
def test_W_feasibility_thresholds(lQ, c3, K, B1, lW2, frac):
    f = stab.W_feasibility(lQ, c3, K, B1, 0.3, 1.0, lW2)
    a_max = f["alpha_max"]
    assert stab.W_matrix(lQ, c3, K, a_max * 1.001, B1, 0.3, 1.0, lW2)[0, 0] < 0
    # At alpha = 0, scaling V_1 (Q, P and c3 together) by s decides W > 0 at s_max.
    s = f["Q_scale_max_at_alpha_0"]
    assert stab.lambda_min(stab.W_matrix(frac * s * lQ, frac * s * c3, K, 0.0, B1, 0.3, 1.0, lW2)) > 0
    assert stab.lambda_min(stab.W_matrix(s * lQ / frac, s * c3 / frac, K, 0.0, B1, 0.3, 1.0, lW2)) < 0
