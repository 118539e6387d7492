"""Shared fixtures: the paper's parameters and random states on SO(3) x (TS^2)^n."""

import numpy as np
import pytest

from cablequad.model.geometry import so3_exp
from cablequad.model.params import Params
from cablequad.model.state import State


def paper_params(**changes) -> Params:
    """The 5-link system of the paper's Sec. 5."""
    p = Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=[0.1] * 5, link_lengths=[0.1] * 5,
               gravity=9.81, force_disturbance=[-0.0125, 0.0125, 0.01], moment_disturbance=[0.03, -0.02, 0.01])
    return p.with_(**changes) if changes else p


def random_params(n: int, rng, disturbances=True, full_inertia=True) -> Params:
    A = rng.normal(size=(3, 3)) * 2e-3
    J = np.diag(rng.uniform(5e-3, 2e-2, 3)) + (A @ A.T if full_inertia else 0.0)
    return Params(mass=rng.uniform(0.3, 1.5), inertia=J, link_masses=rng.uniform(0.01, 0.3, n),
                  link_lengths=rng.uniform(0.05, 0.5, n), gravity=9.81,
                  force_disturbance=rng.normal(size=3) * 0.1 if disturbances else np.zeros(3),
                  moment_disturbance=rng.normal(size=3) * 0.01 if disturbances else np.zeros(3))


def random_state(n: int, rng, spin: float = 1.0) -> State:
    q = rng.normal(size=(n, 3))
    q /= np.linalg.norm(q, axis=1)[:, None]
    w = rng.normal(size=(n, 3)) * spin
    w -= np.sum(w * q, axis=1)[:, None] * q
    return State(x=rng.normal(size=3), v=rng.normal(size=3), R=so3_exp(rng.normal(size=3)),
                 Omega=rng.normal(size=3) * spin, q=q, omega=w)


def curved_cable(n: int, first=0.3, last=1.2) -> np.ndarray:
    """Link directions bending from ``first`` to ``last`` rad off vertical in the x-z plane."""
    th = np.linspace(first, last, n)
    return np.stack([np.sin(th), np.zeros(n), np.cos(th)], axis=1)


@pytest.fixture
def rng():
    return np.random.default_rng(20140101)


# Numba compiles (or loads from cache) on a function's first call, which can take a second: no per-example deadline.
from hypothesis import settings as _settings  # noqa: E402

_settings.register_profile("cablequad", deadline=None, max_examples=100)
_settings.load_profile("cablequad")
