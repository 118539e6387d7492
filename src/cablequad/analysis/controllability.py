"""Controllability of the linear model (paper, Sec. 3.3: "provided that eqn:Lin is controllable").

The PBH test on a balanced pair (:func:`pbh_margin`, :func:`is_controllable`), a staircase reduction
(:func:`controllable_dimension`), and the naive Kalman rank (:func:`kalman_rank`), which fails in double
precision for the paper's n = 5 example.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla


def kalman_rank(A, B, tol=None) -> int:
    """Rank of ``[B, AB, ..., A^(N-1) B]`` by ``numpy.linalg.matrix_rank`` (default tolerance).

    Kept to document its failure: for the paper's n = 5 example the singular values of that matrix run from
    ~2e38 down to ~1e5 (powers of link frequencies up to 35 rad/s), beyond what double precision resolves, and the
    numerical rank is 12 of 26 although the pair is controllable (see :func:`pbh_margin`).

    Parameters
    ----------
    A : array_like, shape (N, N)
        State matrix (e.g. ``A_ol`` of :func:`cablequad.model.linearize`, ``eqn:Lin``).
    B : array_like, shape (N, m)
        Input matrix (e.g. ``B_ol``).
    tol : float, optional
        Singular-value tolerance of ``numpy.linalg.matrix_rank``; ``None`` is NumPy's default.

    Returns
    -------
    int
        The numerical rank of the Kalman controllability matrix.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    blocks = [B]
    for _ in range(A.shape[0] - 1):
        blocks.append(A @ blocks[-1])
    return int(np.linalg.matrix_rank(np.hstack(blocks), tol=tol))


def _balance(A, B):
    """Similarity-balance ``A`` (diagonal scaling, exact in floating point) and carry ``B`` along.

    Controllability is invariant under ``(T^-1 A T, T^-1 B)``; balancing evens out the very different scales
    of the quadrotor and link rows so that a relative singular-value tolerance is meaningful.
    """
    _, (sca, _) = sla.matrix_balance(A, permute=False, separate=True)
    Ab = A * sca[None, :] / sca[:, None]
    Bb = B / sca[:, None]
    # Equilibrate the input columns as well (an input scaling does not change controllability).
    cn = np.linalg.norm(Bb, axis=0)
    cn[cn == 0.0] = 1.0
    return Ab, Bb / cn[None, :]


def _eigenvalue_cluster_means(lams, tol: float) -> list:
    """Means of the groups of two or more eigenvalues closer than ``tol`` (single linkage).

    A defective eigenvalue (a Jordan block of size k) is computed as k values spread by ``~eps^(1/k) |A|``, but
    their mean is accurate to ``~eps |A|`` (it is a trace over a well-separated invariant subspace).
    """
    lams = list(lams)
    groups: list[list] = []
    for lam in lams:
        hit = [g for g in groups if min(abs(lam - mu) for mu in g) <= tol]
        merged = [lam]
        for g in hit:
            merged.extend(g)
            groups.remove(g)
        groups.append(merged)
    return [np.mean(g) for g in groups if len(g) > 1]


def pbh_margin(A, B) -> float:
    """Smallest PBH singular-value ratio ``min_lambda s_min([lambda I - A, B]) / s_max([lambda I - A, B])``.

    Evaluated on the balanced pair (:func:`_balance`) at every computed eigenvalue of ``A`` and at the mean of
    every cluster of nearly equal eigenvalues (so that a defective eigenvalue, e.g. the double integrators of the
    quadrotor position, is tested at an accurate point). By Popov-Belevitch-Hautus the pair is controllable iff
    this is nonzero; an uncontrollable mode gives a ratio at round-off level (~1e-15).

    Parameters
    ----------
    A, B : array_like, shapes (N, N) and (N, m)
        The pair, as in :func:`kalman_rank`.

    Returns
    -------
    float
        The smallest ratio over the test points, in [0, 1]; round-off level (~1e-15) for an uncontrollable pair.
    """
    A, B = _balance(np.asarray(A, dtype=float), np.asarray(B, dtype=float))
    N = A.shape[0]
    lams = np.linalg.eigvals(A)
    # 1e-5 |A| groups the spread of Jordan blocks up to size 3 (eps^(1/3) ~ 6e-6) and nothing else here.
    points = list(lams) + _eigenvalue_cluster_means(lams, 1e-5 * max(1.0, float(np.linalg.norm(A, 2))))
    # A and B are real: the ratio at conj(lambda) equals the one at lambda, so test the upper half-plane only.
    points = [lam for lam in points if lam.imag >= 0.0]
    worst = np.inf
    Bc = B.astype(complex)
    for lam in points:
        s = np.linalg.svd(np.hstack([lam * np.eye(N) - A, Bc]), compute_uv=False)
        worst = min(worst, s[-1] / s[0])
    return float(worst)


def is_controllable(A, B, rtol: float = 1e-10) -> bool:
    """PBH test: ``rank [lambda I - A, B] = N`` at every eigenvalue, decided as ``pbh_margin(A, B) > rtol``.

    ``rtol = 1e-10``: an uncontrollable mode leaves a ratio at the level of the eigenvalue's backward error
    (~1e-15 here, defective eigenvalues included, see :func:`pbh_margin`), 1e-10 is far above that and far below the
    margins of the cable models in the tests (measured >= 3e-5 for n <= 20 with links within 30% of each other).

    Caution: a chain of strongly unequal links can have a mode localised far down the cable whose amplitude at
    the quadrotor is exponentially small; its margin then falls to round-off (e.g. n = 20, masses 0.01-0.5 kg,
    lengths 0.05-0.5 m gives 1e-11 to 1e-15 depending on the draw) and no double-precision test can tell it
    from an uncontrollable one,
    although such a chain is controllable in exact arithmetic.

    Parameters
    ----------
    A, B : array_like, shapes (N, N) and (N, m)
        The pair, as in :func:`kalman_rank`.
    rtol : float, optional
        Threshold on :func:`pbh_margin` (dimensionless); see above for the default.

    Returns
    -------
    bool
        Whether the margin exceeds ``rtol``.
    """
    return pbh_margin(A, B) > rtol


def controllable_dimension(A, B, rtol: float = 1e-9) -> int:
    """Dimension of the controllable subspace by the orthogonal staircase (Van Dooren) reduction.

    Each step takes the SVD of the current input block, keeps the directions with singular value above
    ``rtol * max(|A|, |B|)`` and moves on to the coupling of the remaining directions; no powers of ``A`` are
    formed, so it is backward stable (unlike :func:`kalman_rank`). It measures *structural* reach, one coupling
    at a time: it can report full dimension while :func:`pbh_margin` is at round-off (a localised mode, see
    :func:`is_controllable`), so use the PBH margin to judge how controllable a pair is.

    Parameters
    ----------
    A, B : array_like, shapes (N, N) and (N, m)
        The pair, as in :func:`kalman_rank`.
    rtol : float, optional
        Relative singular-value threshold of each staircase step (dimensionless).

    Returns
    -------
    int
        The dimension of the controllable subspace, between 0 and N.
    """
    A, B = _balance(np.asarray(A, dtype=float), np.asarray(B, dtype=float))
    N = A.shape[0]
    tol = rtol * max(np.linalg.norm(A, 2), np.linalg.norm(B, 2))
    Ar, Bk, found = A.copy(), B.copy(), 0
    while found < N:
        U, s, _ = np.linalg.svd(Bk)
        r = int(np.sum(s > tol))
        if r == 0:
            return found
        found += r
        if found == N:
            return N
        T = U.T @ Ar @ U
        Bk, Ar = T[r:, :r], T[r:, r:]
    return found


