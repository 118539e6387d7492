"""Drawing the samples of a campaign, reproducibly, and validating each before anything runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import ScenarioError
from ...schema import input_error, path
from .spec import SWING_KEY, CampaignError, MonteCarloSpec, ParameterSpec


# ---- drawing samples ---------------------------------------------------------------------------------------------
def swing_overrides(n_links: int, angle_deg: float) -> dict:
    """Overrides putting the whole cable straight at ``angle_deg`` from e3 (down), rotated about e2, at rest.

    Parameters
    ----------
    n_links : int
        The number of links n.
    angle_deg : float
        The angle between every link direction q_i and e3, deg (positive towards +e1).

    Returns
    -------
    dict
        ``initial.link_directions`` (n unit vectors ``[sin a, 0, cos a]``) and ``initial.link_angular_velocities``
        (n zero vectors, rad/s), for :meth:`~cablequad.scenario.Scenario.with_overrides`.
    """
    a = math.radians(angle_deg)
    q = [math.sin(a), 0.0, math.cos(a)]
    return {"initial.link_directions": [list(q) for _ in range(n_links)],
            "initial.link_angular_velocities": [[0.0, 0.0, 0.0] for _ in range(n_links)]}


def _draw(p: ParameterSpec, rng: np.random.Generator):
    """One value of one parameter (a scalar, or a list of ``p.size``), plain Python."""
    shape = None if p.size is None else (p.size,)
    if p.dist == "uniform":
        a = rng.uniform(p.args["low"], p.args["high"], size=shape)
    elif p.dist == "normal":
        a = rng.normal(p.args["mean"], p.args["std"], size=shape)
        if "clip" in p.args:
            a = np.clip(a, *p.args["clip"])
    else:
        values = p.args["values"]
        conv = float if p.kind == "float64" else (lambda v: v)
        if p.whole:
            return [conv(x) for x in values[int(rng.integers(len(values)))]]
        idx = rng.integers(len(values), size=shape)
        return conv(values[int(idx)]) if p.size is None else [conv(values[i]) for i in idx]
    return a.tolist() if p.size is not None else float(a)


def draw_sample(spec: MonteCarloSpec, rng: np.random.Generator, n_links: int) -> tuple[dict, dict]:
    """Draw one sample of every sampled key, in table order, from ``rng``.

    Parameters
    ----------
    spec : MonteCarloSpec
        The sampled keys and their distributions.
    rng : numpy.random.Generator
        The generator every draw comes from (the same state gives the same sample, bit for bit).
    n_links : int
        The number of links n (sizes the overrides of ``initial.swing_angle_deg``).

    Returns
    -------
    tuple of dict
        The drawn value of each key (a number, or a list for a list-valued key, in the key's unit), and what
        :meth:`~cablequad.scenario.Scenario.with_overrides` receives for it (``initial.swing_angle_deg`` becomes
        :func:`swing_overrides`).
    """
    drawn: dict[str, Any] = {}
    overrides: dict[str, Any] = {}
    for p in spec.parameters:
        v = drawn[p.key] = _draw(p, rng)
        if p.key == SWING_KEY:
            overrides.update(swing_overrides(n_links, v))
        else:
            overrides[p.key] = v
    return drawn, overrides


@dataclass(frozen=True)
class Samples:
    """The drawn samples of a campaign.

    Parameters
    ----------
    columns : list of str
        The sampled columns (:attr:`MonteCarloSpec.columns`).
    values : list of dict
        ``values[i]`` maps each column to sample ``i``'s value.
    overrides : list of dict
        ``overrides[i]`` is what :meth:`~cablequad.scenario.Scenario.with_overrides` receives for sample ``i``.
    """

    columns: list
    values: list
    overrides: list


def draw_samples(spec: MonteCarloSpec, base, n: int, seed: int) -> Samples:
    """Draw ``n`` samples reproducibly: sample ``i`` depends only on ``seed`` and ``i``.

    Sample ``i`` uses ``default_rng(SeedSequence(seed).spawn(n)[i])``, parameters in table order, so it does not
    depend on ``n``, the workers or the engine.

    Parameters
    ----------
    spec : MonteCarloSpec
        The sampled keys and their distributions.
    base : cablequad.scenario.Scenario
        The base scenario (its number of links sizes the swing overrides).
    n : int
        The number of samples.
    seed : int
        The campaign's seed.

    Returns
    -------
    Samples
        The values by column and the overrides of each sample.
    """
    return draw_indices(spec, base, range(n), seed)


def draw_indices(spec: MonteCarloSpec, base, indices, seed: int) -> Samples:
    """Draw the samples ``indices`` of the campaign of seed ``seed``, each as :func:`draw_samples` draws it.

    Sample ``i`` comes from ``default_rng(SeedSequence(seed, spawn_key=(i,)))``, which is
    ``SeedSequence(seed).spawn(n)[i]`` for any ``n > i``: a chunk of a campaign is drawn when it is submitted,
    without drawing the others, and equals the slice of the whole draw bit for bit.

    Parameters
    ----------
    spec : MonteCarloSpec
        The campaign's ``[montecarlo]`` table.
    base : cablequad.scenario.Scenario
        The scenario sampled (``base.params.n`` links).
    indices : iterable of int
        The sample indices, each >= 0, in the order wanted.
    seed : int
        The seed of the whole campaign.

    Returns
    -------
    Samples
        The values by column and the overrides of each sample, in the order of ``indices``.
    """
    values, overrides = [], []
    for i in indices:
        drawn, ov = draw_sample(spec, np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(int(i),))),
                                base.params.n)
        row: dict[str, Any] = {}
        for p in spec.parameters:
            v = drawn[p.key]
            row.update(zip(p.columns, [v] if p.size is None else v))
        values.append(row)
        overrides.append(ov)
    return Samples(spec.columns, values, overrides)


def _culprit(spec: MonteCarloSpec, err: ScenarioError) -> str:
    where = err.field.removeprefix("scenario.")
    for p in spec.parameters:
        targets = ("initial.link_directions", "initial.link_angular_velocities") if p.key == SWING_KEY else (p.key,)
        if any(where == t or where.startswith(t + "[") or where.startswith(t + ".") for t in targets):
            return path("scenario.montecarlo.parameters", (p.key,))
    return "scenario.montecarlo.parameters"


def validate_samples(spec: MonteCarloSpec, base, samples: Samples) -> None:
    """Check every sampled scenario (``base.check_overrides``, what ``with_overrides`` raises) before anything runs.

    Parameters
    ----------
    spec : MonteCarloSpec
        The sampled keys (to name the key behind an invalid sample).
    base : cablequad.scenario.Scenario
        The base scenario.
    samples : Samples
        The drawn samples.

    Raises
    ------
    CampaignError
        For the first invalid sample, naming the sampled key and the scenario's problem (prefixed by the file).
    """
    for i, ov in enumerate(samples.overrides):
        try:
            base.check_overrides(**ov)
        except ScenarioError as e:
            clip = " (give clip = [low, high] to keep a normal distribution in range)" \
                if any(p.dist == "normal" and "clip" not in p.args for p in spec.parameters) else ""
            raise input_error(_culprit(spec, e), f"sample {i} gives an invalid scenario: {e.field}: {e.reason}{clip}",
                              base.source, CampaignError) from None


