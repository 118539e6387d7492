"""The checkable sufficient conditions of Prop. 3 (``prop:SA1``, proof in Appendix C) for a scenario.

:func:`analyze` evaluates, for a scenario whose controller has a linear design (``geometric`` or
``linear_simplified``), the linear facts of Sec. 3.3 (controllability by PBH, the closed loop ``A`` of ``eqn:delu``
and its spectrum, the Lyapunov matrix ``P``) and each condition of the proof that can be checked with numbers:

========================================  =====================================================================
``hurwitz``                               ``A`` Hurwitz (value: spectral abscissa, bound 0)
``c2_bound``                              ``eqn:c2`` (value: c_2, bound: the min, corrected; see below)
``W2_positive_definite``                  ``W_2 > 0`` of ``eqn:dotV2`` (value: lambda_min(W_2), bound 0)
``disturbance_within_saturation``         ``delta < k_z sigma`` (value: ``|Delta_x|_inf``, bound ``k_z sigma``)
``W_positive_definite``                   ``W > 0`` of part e) (value: lambda_min(W), bound 0)
========================================  =====================================================================

Each is a dict ``{name, holds, value, bound, meaning}`` (plus ``details`` where there is more to show);
``holds`` is ``None`` where the condition cannot be computed, and ``meaning`` then says why.

What the printed proof gets wrong, and what is computed instead (see ``docs/paper-notes.md``):

- ``eqn:c2``'s second term is printed ``4 k_Omega / (8 k_R lambda_M + (k_Omega + B_2)^2)``; ``W_2 > 0`` as printed
  is equivalent to ``c_2 < 4 k_R k_Omega / (8 k_R lambda_M + (k_Omega + B_2)^2)`` (:func:`c2_bounds`, the printed
  term is also dimensionally inconsistent: 1/(N m s) instead of 1/s). The first term,
  ``sqrt(k_R lambda_m) / lambda_M``, is not about ``W_2`` but makes the lower bound ``M_21`` of ``V_2`` positive
  definite. ``c2_bound`` is judged on the corrected bound; the literal one is in its ``details``.
- ``z = [z_1, z_2]^T in R^2`` in ``W``: ``z_1`` is in R^(4n+6), so ``W`` acts on ``[|z_1|, |z_2|]``.
- ``K_zm = sqrt(3) (2n+3) |K_z|_max`` is consistent (it is ``sqrt(3(2n+3))`` for ``|K_z|_2`` times ``sqrt(2n+3)``
  for ``|sat(e_x)|``, and ``sigma K_zm`` bounds ``|K_z sat(e_x)|``); it is used as printed with this package's
  ``K_z = [k_z I_3, 0]`` (so ``|K_z|_max = k_z``), and a sharper ``sqrt(3) k_z`` is reported alongside.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.geometric import Geometric, LinearSimplified, attitude_gains, lyapunov_weight_matrix, translational_gains
from ..errors import CablequadInputError

ANALYZABLE_KINDS = ("geometric", "linear_simplified")


# ------------------------------------------------------------------------------------------------------------
# The formulas of the proof (each a plain function of numbers, tested on its own)
# ------------------------------------------------------------------------------------------------------------
def inertia_extremes(J) -> tuple[float, float]:
    """``(lambda_m, lambda_M)``: smallest and largest eigenvalue of ``J`` (kg m^2)."""
    ev = np.linalg.eigvalsh(np.asarray(J, dtype=float))
    return float(ev[0]), float(ev[-1])


def d_gain(J) -> float:
    """``|2J - tr(J) I|_2``, so that ``|d| <= d_gain(J) |Omega_c|`` for ``d = (2J - tr(J) I) R^T R_c Omega_c``."""
    J = np.asarray(J, dtype=float)
    return float(np.linalg.norm(2.0 * J - np.trace(J) * np.eye(3), 2))


def c2_bounds(J, k_R: float, k_Omega: float, B2: float) -> dict:
    """The terms of ``eqn:c2`` (1/s).

    Returns ``{"M21": sqrt(k_R lambda_m)/lambda_M, "W2": 4 k_R k_Omega/(8 k_R lambda_M + (k_Omega + B2)^2),
    "printed_second": 4 k_Omega/(8 k_R lambda_M + (k_Omega + B2)^2), "bound": min(M21, W2),
    "printed_bound": min(M21, printed_second)}``.

    ``c_2 < M21`` iff ``M_21 > 0`` (the lower bound of ``V_2``, ``eqn:ffff1``); ``c_2 < W2`` iff ``W_2 > 0``
    (``eqn:dotV2``). The printed second term lacks the factor ``k_R`` of its numerator.
    """
    lm, lM = inertia_extremes(J)
    den = 8.0 * k_R * lM + (k_Omega + B2) ** 2
    m21 = math.sqrt(k_R * lm) / lM
    w2 = 4.0 * k_R * k_Omega / den
    printed = 4.0 * k_Omega / den
    return {"M21": m21, "W2": w2, "printed_second": printed, "bound": min(m21, w2), "printed_bound": min(m21, printed)}


def W2_matrix(c2: float, k_R: float, k_Omega: float, B2: float, lambda_M: float) -> np.ndarray:
    """``W_2 = [[c2 k_R, -c2 (k_Omega + B2)/2], [-c2 (k_Omega + B2)/2, k_Omega - 2 c2 lambda_M]]`` (``eqn:dotV2``)."""
    off = -0.5 * c2 * (k_Omega + B2)
    return np.array([[c2 * k_R, off], [off, k_Omega - 2.0 * c2 * lambda_M]])


def M21_matrix(c2: float, k_R: float, lambda_m: float, lambda_M: float) -> np.ndarray:
    """``M_21 = [[k_R, -c2 lambda_M], [-c2 lambda_M, lambda_m]] / 2``, the lower bound of ``V_2`` (``eqn:ffff1``)."""
    return 0.5 * np.array([[k_R, -c2 * lambda_M], [-c2 * lambda_M, lambda_m]])


def alpha(psi1: float) -> float:
    """``alpha = sqrt(psi1 (2 - psi1))``: ``|e_R| <= alpha`` where ``Psi <= psi1`` (it is the sine of the angle)."""
    return math.sqrt(max(0.0, psi1 * (2.0 - psi1)))


def psi_from_alpha(a: float) -> float:
    """Inverse of :func:`alpha` on ``[0, 1]``: ``psi = 1 - sqrt(1 - a^2)`` (written to keep precision for small a)."""
    a = min(max(a, 0.0), 1.0)
    return a * a / (1.0 + math.sqrt(1.0 - a * a))


def max_abs(K) -> float:
    """``|K|_max = max |k_ij|`` (the printed ``max{a_mn}``, read with absolute values)."""
    return float(np.max(np.abs(np.asarray(K, dtype=float))))


def K_max_printed(Kx, Kxd) -> float:
    """``K_max = max(|K_x|_max, |K_xd|_max) sqrt(3 (2n+3))`` (bounds ``|K_x|_2`` and ``|K_xd|_2``)."""
    cols = np.asarray(Kx).shape[1]
    return max(max_abs(Kx), max_abs(Kxd)) * math.sqrt(3.0 * cols)


def K_zm_printed(kz_max: float, n: int) -> float:
    """``K_zm = sqrt(3) (2n+3) |K_z|_max`` as printed (``sigma K_zm`` bounds ``|K_z sat_sigma(e_x)|``)."""
    return math.sqrt(3.0) * (2 * n + 3) * kz_max


def W_matrix(lambda_min_Q: float, c3: float, K_max: float, alpha_: float, B1: float, sigma: float, K_zm: float,
             lambda_min_W2: float) -> np.ndarray:
    """``W`` of part e) on ``[|z_1|, |z_2|]``:
    ``[[lambda_min(Q) - 2 c3 K_max alpha, -c3 (B1 + sigma K_zm)/2], [-c3 (B1 + sigma K_zm)/2, lambda_min(W_2)]]``."""
    off = -0.5 * c3 * (B1 + sigma * K_zm)
    return np.array([[lambda_min_Q - 2.0 * c3 * K_max * alpha_, off], [off, lambda_min_W2]])


def lambda_min(W) -> float:
    """Smallest eigenvalue of a symmetric matrix."""
    return float(np.linalg.eigvalsh(np.asarray(W, dtype=float))[0])


def W_feasibility(lambda_min_Q: float, c3: float, K_max: float, B1: float, sigma: float, K_zm: float,
                  lambda_min_W2: float) -> dict:
    """What it would take for ``W > 0`` with these constants.

    ``W_11 > 0`` needs ``alpha < lambda_min(Q) / (2 c3 K_max)`` whatever the scale of ``Q`` (``P`` and ``c3`` scale
    with ``Q``); given that, ``det W > 0`` holds once ``V_1`` is weighted by ``s`` (i.e. ``Q -> s Q``) with
    ``s < (lambda_min(Q) - 2 c3 K_max alpha) lambda_min(W_2) / (c3 (B1 + sigma K_zm)/2)^2``.
    Returns ``alpha_max`` and the matching ``psi1_max`` (``Psi`` bound), and ``Q_scale_max`` at ``alpha = 0``.
    """
    a_max = lambda_min_Q / (2.0 * c3 * K_max) if c3 * K_max > 0 else math.inf
    off = 0.5 * c3 * (B1 + sigma * K_zm)
    s_max = (lambda_min_Q * lambda_min_W2 / off ** 2) if (off > 0 and lambda_min_W2 > 0) else None
    return {"alpha_max": a_max, "psi1_max": psi_from_alpha(a_max) if a_max < 1 else 1.0,
            "Q_scale_max_at_alpha_0": s_max}


# ------------------------------------------------------------------------------------------------------------
# The measurement along a simulated run
# ------------------------------------------------------------------------------------------------------------
def _measure_run(scenario) -> dict:
    """Simulate the scenario and measure ``max |Omega_c|`` and ``max Psi`` over its recorded samples."""
    from ..simulation.loop import simulate

    traj = simulate(scenario)
    d = traj.diagnostics
    wc = np.linalg.norm(d["Omega_c"], axis=1)
    psi = d["Psi"]
    finite_wc, finite_psi = wc[np.isfinite(wc)], psi[np.isfinite(psi)]
    return {
        "termination": traj.termination.value,
        "message": traj.message,
        "t_end": float(traj.t_end),
        "samples": len(traj),
        "completed": traj.termination.value == "completed",
        "omega_c_max": float(finite_wc.max()) if finite_wc.size else None,
        "psi_max_observed": float(finite_psi.max()) if finite_psi.size else None,
    }


def _run_note(run: dict | None) -> str:
    if run is None:
        return ""
    if run["completed"]:
        return f"over the recorded samples of the scenario's run (0 to {run['t_end']:g} s)"
    return (f"over the {run['samples']} recorded samples of the scenario's run, which stopped early "
            f"({run['message']}): only what it computed up to t = {run['t_end']:g} s is used")


def _cond(name, holds, value, bound, meaning, **details):
    out = {"name": name, "holds": None if holds is None else bool(holds),
           "value": None if value is None else float(value), "bound": None if bound is None else float(bound),
           "meaning": meaning}
    if details:
        out["details"] = details
    return out


# ------------------------------------------------------------------------------------------------------------
# analyze
# ------------------------------------------------------------------------------------------------------------
def analyze(scenario, omega_c_max: float | None = None) -> dict:
    """Linear facts and the checkable sufficient conditions of Prop. 3 for ``scenario`` (JSON-ready dict).

    Parameters
    ----------
    scenario : Scenario
        A validated :class:`~cablequad.scenario.Scenario` whose controller is ``geometric`` or
        ``linear_simplified``.
    omega_c_max : float, optional
        A bound on ``|Omega_c|`` (rad/s, body frame) for ``B_2``; ``None`` measures it along a simulation of the
        scenario itself (full geometric controller only).

    Returns
    -------
    dict
        Keys ``controllable``, ``pbh_margin``, ``spectral_abscissa`` (1/s), ``closed_loop_eigenvalues``
        (``[re, im]`` pairs, 1/s, largest real part first), ``lyapunov_P_condition`` (``None`` when ``A`` is not
        Hurwitz), ``gains``, ``conditions`` (see the module docstring), ``simulation`` (what the measuring run
        did, or why there was none) and a few descriptive keys.

    Raises
    ------
    CablequadInputError
        For a controller kind other than :data:`ANALYZABLE_KINDS` or a bad ``omega_c_max``.
    """
    from ..control import design
    from ..model.linearization import linearize
    from .controllability import pbh_margin
    cfg = scenario.controller
    kind = getattr(cfg, "kind", None)
    if kind not in ANALYZABLE_KINDS or not isinstance(cfg, (Geometric, LinearSimplified)):
        raise CablequadInputError(f"scenario.controller.kind: analyze needs a controller with a linear design "
                                  f"(geometric or linear_simplified), got '{kind}'")
    if omega_c_max is not None and not (math.isfinite(omega_c_max) and omega_c_max >= 0.0):
        raise CablequadInputError(f"--omega-c-max: must be a finite number >= 0 (rad/s), got {omega_c_max!r}")
    params = scenario.params
    n = params.n
    full = kind == "geometric"

    # ---- Sec. 3.3: the linear model, controllability, the closed loop and P -----------------------------------
    model = linearize(params)
    margin = pbh_margin(model.A_ol, model.B_ol)
    try:
        Kx, Kxd = translational_gains(cfg, params)
    except ValueError as exc:  # LQR without a stabilising solution
        raise CablequadInputError(f"scenario.controller.gains: {exc}") from None
    A = design.closed_loop(model, Kx, Kxd)
    lam = np.linalg.eigvals(A)
    lam = lam[np.lexsort((-lam.imag, -lam.real))]
    abscissa = float(lam.real.max())
    hurwitz = abscissa < -1e-12 * max(1.0, float(np.linalg.norm(A, 2)))
    Q = lyapunov_weight_matrix(cfg.lyapunov_Q, n)
    cert = None
    if hurwitz:
        try:
            cert = design.lyapunov(model, Kx, Kxd, Q=Q)
        except ValueError:  # Hurwitz to the tolerance above, but no positive-definite P in floating point
            cert = None
    kR, kW = attitude_gains(cfg, params, Kx)
    c2 = float(cfg.c_2)
    kz = float(cfg.k_z) if cfg.integral else 0.0
    sigma = float(cfg.sigma)

    # ---- the measuring run (only for what it is needed for and only where it can run) ------------------------
    need_psi = cfg.psi_max is None and cert is not None
    run = None
    run_reason = None
    if full and (omega_c_max is None or need_psi):
        if cert is None and cfg.integral:
            run_reason = "not run: the controller cannot be built (its integral term needs P, and A is not Hurwitz)"
        else:
            run = _measure_run(scenario)
    elif not full:
        run_reason = "not run: linear_simplified has no attitude loop (Omega_c, Psi) to measure"
    else:
        run_reason = "not run: --omega-c-max and psi_max given"

    conditions = []

    # hurwitz
    conditions.append(_cond(
        "hurwitz", hurwitz, abscissa, 0.0,
        "the closed loop A of eqn:delu is Hurwitz (value: its spectral abscissa, 1/s, must be < 0); Sec. 3.3 needs "
        "it for the Lyapunov matrix P (A^T P + P A = -Q) on which e_x and V_1 rest"))

    # c2_bound and W2
    lm, lM = inertia_extremes(params.inertia)
    dg = d_gain(params.inertia)
    if not full and omega_c_max is None:
        wc_max, wc_src = None, ("not computable: linear_simplified (Sec. 3) has no attitude dynamics, so there is no "
                                "Omega_c to bound; give --omega-c-max to evaluate the attitude gains anyway")
    elif omega_c_max is not None:
        wc_max, wc_src = float(omega_c_max), f"max|Omega_c| = {omega_c_max:g} rad/s given by the user (--omega-c-max)"
    elif run is not None and run["omega_c_max"] is not None:
        wc_max = run["omega_c_max"]
        wc_src = f"max|Omega_c| = {wc_max:.6g} rad/s measured {_run_note(run)}"
    else:
        wc_max = None
        wc_src = ("not computable: no bound on |Omega_c| (" + (run_reason or "the run recorded no Omega_c")
                  + "); give --omega-c-max")
    if wc_max is not None:
        B2 = dg * wc_max
        cb = c2_bounds(params.inertia, kR, kW, B2)
        W2 = W2_matrix(c2, kR, kW, B2, lM)
        lW2 = lambda_min(W2)
        conditions.append(_cond(
            "c2_bound", c2 < cb["bound"], c2, cb["bound"],
            "eqn:c2: c_2 < min{sqrt(k_R lambda_m)/lambda_M, 4 k_R k_Omega/(8 k_R lambda_M + (k_Omega + B_2)^2)} "
            "(value c_2, 1/s). The first term makes V_2's lower bound M_21 positive definite, the second W_2; the "
            "paper prints the second without the factor k_R in its numerator (dimensionally inconsistent), its "
            f"literal value is details.printed_bound. B_2 = |2J - tr(J) I|_2 max|Omega_c| with {wc_src}",
            B2=B2, omega_c_max=wc_max, d_gain=dg, lambda_m=lm, lambda_M=lM, k_R=kR, k_Omega=kW,
            M21_term=cb["M21"], W2_term=cb["W2"], printed_second_term=cb["printed_second"],
            printed_bound=cb["printed_bound"], holds_printed=bool(c2 < cb["printed_bound"])))
        conditions.append(_cond(
            "W2_positive_definite", lW2 > 0.0, lW2, 0.0,
            "W_2 = [[c_2 k_R, -c_2 (k_Omega + B_2)/2], [., k_Omega - 2 c_2 lambda_M]] > 0 (eqn:dotV2; value "
            f"lambda_min(W_2)): the attitude Lyapunov function V_2 decreases; B_2 = {B2:.6g} N m from {wc_src}",
            W2=W2.tolist()))
    else:
        conditions.append(_cond("c2_bound", None, c2, None, "eqn:c2: " + wc_src))
        conditions.append(_cond("W2_positive_definite", None, None, 0.0, "W_2 > 0 (eqn:dotV2): " + wc_src))
        lW2 = None

    # disturbance_within_saturation
    delta = float(np.max(np.abs(params.force_disturbance)))
    if cfg.integral:
        conditions.append(_cond(
            "disturbance_within_saturation", delta < float(cfg.k_z) * sigma, delta, float(cfg.k_z) * sigma,
            "delta < k_z sigma with delta = |Delta_x|_inf of the scenario (N): the equilibrium p_eq = Delta_x/k_z of "
            "the integral lies inside the linear range of sat_sigma, so V_1's integral term is positive definite"))
    else:
        conditions.append(_cond(
            "disturbance_within_saturation", None, delta, float(cfg.k_z) * sigma,
            "not computable: the integral terms are off (integral = false), so there is no e_x to compensate "
            "Delta_x; the condition concerns the integral of V_1"))

    # W_positive_definite
    conditions.append(_W_condition(cfg, params, model, Kx, Kxd, cert, lW2, wc_src, run, run_reason, kz, sigma,
                                   full, omega_c_max))

    return {
        "scenario_file": str(scenario.source) if scenario.source else None,
        "controller_kind": kind,
        "n_links": n,
        "controllable": bool(margin > 1e-10),
        "pbh_margin": margin,
        "spectral_abscissa": abscissa,
        "closed_loop_eigenvalues": [[float(z.real), float(z.imag)] for z in lam],
        "lyapunov_P_condition": None if cert is None else cert.condition_number,
        "lyapunov_Q_min_eigenvalue": float(np.linalg.eigvalsh(Q)[0]),
        "gains": {"source": cfg.gains, "structure": cfg.gain_structure if cfg.gains == "paper" else None,
                  "Kx": Kx.tolist(), "Kxd": Kxd.tolist(), "k_R": kR, "k_Omega": kW, "k_I": float(cfg.k_I), "c_2": c2,
                  "k_z": float(cfg.k_z), "sigma": sigma, "integral": bool(cfg.integral)},
        "conditions": conditions,
        "simulation": run if run is not None else {"reason": run_reason},
    }


def _W_condition(cfg, params, model, Kx, Kxd, cert, lW2, wc_src, run, run_reason, kz, sigma, full, omega_c_max):
    n = params.n
    name = "W_positive_definite"
    if cert is None:
        return _cond(name, None, None, 0.0, "not computable: A is not Hurwitz, so there is no Lyapunov matrix P "
                                            "(c_3 = 2 |P BB B|_2 needs it)")
    if lW2 is None:
        return _cond(name, None, None, 0.0, "not computable: needs lambda_min(W_2), which needs B_2: " + wc_src)
    if cfg.psi_max is not None:
        psi1, psi_src = float(cfg.psi_max), f"psi_1 = psi_max = {cfg.psi_max:g} from the scenario"
    elif run is not None and run["psi_max_observed"] is not None:
        psi1 = run["psi_max_observed"]
        psi_src = (f"psi_1 = max Psi = {psi1:.6g} observed {_run_note(run)} (the scenario sets no psi_max; a bound "
                   "observed on one run is not the invariance of D_1 that the proof assumes)")
    else:
        why = ("linear_simplified has no attitude loop" if not full else (run_reason or "the run recorded no Psi"))
        return _cond(name, None, None, 0.0, f"not computable: no bound psi_1 on Psi ({why}); set psi_max")
    lQ = cert.lambda_min_Q
    c3 = 2.0 * float(np.linalg.norm(cert.PB @ model.B, 2))
    Kmax = K_max_printed(Kx, Kxd)
    Kzm = K_zm_printed(kz, n)
    B1 = float(params.M00 * params.gravity)
    a = alpha(psi1)
    W = W_matrix(lQ, c3, Kmax, a, B1, sigma, Kzm, lW2)
    lW = lambda_min(W)
    holds = lW > 0.0 and psi1 < 1.0
    # The same matrix with the sharpest constants available for these gains (for comparison only).
    # |Kx x + Kxd xd| <= |[Kx, Kxd]|_2 |z_1| replaces 2 K_max |z_1| of eqn:normA; |K_z sat(e_x)| <= sqrt(3) k_z sigma.
    K_sharp = 0.5 * float(np.linalg.norm(np.hstack([Kx, Kxd]), 2))
    Kzm_sharp = math.sqrt(3.0) * kz
    W_sharp = W_matrix(lQ, c3, K_sharp, a, B1, sigma, Kzm_sharp, lW2)
    feas = W_feasibility(lQ, c3, Kmax, B1, sigma, Kzm, lW2)
    domain = "" if psi1 < 1.0 else (f" psi_1 = {psi1:.6g} >= 1 is outside the domain D_1 (Psi < psi_1 < 1) of the "
                                    "proof, so the condition fails whatever lambda_min(W).")
    meaning = (
        "W = [[lambda_min(Q) - 2 c_3 K_max alpha, -c_3 (B_1 + sigma K_zm)/2], [., lambda_min(W_2)]] > 0 (part e) of "
        "the proof; value lambda_min(W)), acting on [|z_1|, |z_2|] (printed as z = [z_1, z_2] in R^2, but z_1 is in "
        f"R^(4n+6)). Constants as printed: c_3 = 2|P BB B|_2, K_max = max(|K_x|_max, |K_xd|_max) sqrt(3(2n+3)), "
        f"K_zm = sqrt(3)(2n+3)|K_z|_max with K_z = [k_z I_3, 0] (consistent: sqrt(3(2n+3)) for |K_z|_2 times "
        f"sqrt(2n+3) for |sat|), B_1 = |M00 g e3|, alpha = sqrt(psi_1(2 - psi_1)) with {psi_src}. These constants "
        "are very conservative: details.psi1_max is the largest psi_1 for which W_11 > 0 at any scale of Q, and "
        "details.lambda_min_W_sharp uses |[K_x, K_xd]|_2 and sqrt(3) k_z instead." + domain)
    return _cond(name, holds, lW, 0.0, meaning,
                 W=W.tolist(), lambda_min_Q=lQ, c3=c3, K_max=Kmax, K_zm=Kzm, K_z_max=kz, B1=B1, sigma=sigma,
                 psi1=psi1, alpha=a, lambda_min_W2=lW2, lambda_min_W_sharp=lambda_min(W_sharp),
                 K_max_sharp=K_sharp, K_zm_sharp=Kzm_sharp, **feas)


# ------------------------------------------------------------------------------------------------------------
# Text report
# ------------------------------------------------------------------------------------------------------------
def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.6g}"


def format_report(report: dict, eigenvalues_shown: int = 6) -> str:
    """A readable table of ``report`` (from :func:`analyze`): the conditions, then the eigenvalue summary.

    Parameters
    ----------
    report : dict
        What :func:`analyze` returned.
    eigenvalues_shown : int, optional
        How many distinct closed-loop eigenvalues (largest real parts first) to list.

    Returns
    -------
    str
        The report as lines of text (what ``cablequad analyze`` prints).
    """
    lines = [f"cablequad analyze: {report['scenario_file'] or '(scenario)'}  controller {report['controller_kind']}, "
             f"n = {report['n_links']}, gains {report['gains']['source']}"
             + (f" ({report['gains']['structure']})" if report["gains"]["structure"] else ""), ""]
    rows = [("condition", "holds", "value", "bound")]
    for c in report["conditions"]:
        holds = "n/a" if c["holds"] is None else _fmt(c["holds"])
        rows.append((c["name"], holds, _fmt(c["value"]), _fmt(c["bound"])))
    w = [max(len(r[k]) for r in rows) for k in range(4)]
    for i, r in enumerate(rows):
        lines.append("  ".join(s.ljust(w[k]) if k == 0 else s.rjust(w[k]) for k, s in enumerate(r)).rstrip())
        if i == 0:
            lines.append("  ".join("-" * x for x in w))
    lines.append("")
    for c in report["conditions"]:
        lines.append(f"{c['name']}: {c['meaning']}")
    lines.append("")
    lam = report["closed_loop_eigenvalues"]
    lines.append(f"linear model: controllable {_fmt(report['controllable'])} (PBH margin {report['pbh_margin']:.3g}); "
                 f"closed loop A: {len(lam)} eigenvalues, spectral abscissa {report['spectral_abscissa']:.6g} 1/s; "
                 f"cond(P) {_fmt(report['lyapunov_P_condition'])}")
    lines.append("eigenvalues with the largest real parts (1/s):")
    groups: list[list] = []  # equal eigenvalues (the x and y directions of a symmetric system) shown once
    for re, im in (z for z in lam if z[1] >= 0.0):
        if groups and abs(complex(re, im) - complex(*groups[-1][0])) <= 1e-8 * max(1.0, abs(complex(re, im))):
            groups[-1][1] += 1
        else:
            groups.append([(re, im), 1])
    for (re, im), count in groups[:eigenvalues_shown]:
        lines.append(f"  {re:+.6g}" + (f" +/- {im:.6g}i" if im > 0 else "") + (f"  (x{count})" if count > 1 else ""))
    sim = report["simulation"]
    if "termination" in sim:
        lines.append(f"measuring run: {sim['termination']} at t = {sim['t_end']:g} s ({sim['samples']} samples); "
                     f"max|Omega_c| {_fmt(sim['omega_c_max'])} rad/s, max Psi {_fmt(sim['psi_max_observed'])}")
    else:
        lines.append(f"measuring run: {sim['reason']}")
    return "\n".join(lines)


__all__ = ["ANALYZABLE_KINDS", "K_max_printed", "K_zm_printed", "M21_matrix", "W2_matrix", "W_feasibility",
           "W_matrix", "alpha", "analyze", "c2_bounds", "d_gain", "format_report", "inertia_extremes", "lambda_min",
           "max_abs", "psi_from_alpha"]
