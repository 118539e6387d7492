"""Monte Carlo campaigns: many runs of one scenario with some keys drawn from distributions.

The scenario's ``[montecarlo]`` table names the distributions (dotted scenario keys, as in
:meth:`~cablequad.scenario.Scenario.with_overrides`) and the convergence criterion::

    [montecarlo.parameters]
    "initial.swing_angle_deg" = { dist = "uniform", low = 0.0, high = 60.0 }      # derived, see below
    "cable.link_masses" = { dist = "normal", mean = 0.1, std = 0.01, clip = [0.01, 1.0] }   # every entry
    "environment.force_disturbance" = { dist = "normal", mean = [0, 0, 0], std = 0.01 }
    "controller.k_x" = { dist = "choice", values = [8.0, 12.8, 16.0] }
    [montecarlo.convergence]
    position_tolerance = 0.01         # m, |x - x_d| at the end (and the band of the settling time)
    deflection_tolerance_deg = 2.0    # deg, largest link deflection from e3 at the end

Distributions: ``uniform`` (``low``, ``high``), ``normal`` (``mean``, ``std`` >= 0, optional ``clip = [lo, hi]``),
``choice`` (``values``: numbers, booleans or strings; for a list-valued key each value may also be a whole list).
For a list-valued key (e.g. ``cable.link_masses``) each entry is drawn independently; ``low``/``high``/``mean``/
``std`` may be one number (every entry) or one per entry. ``initial.swing_angle_deg`` is derived: the whole cable
is rotated about e2 by that angle from the vertical, links straight and at rest (``q_i = [sin a, 0, cos a]``,
``omega_i = 0``); it cannot be combined with ``initial.link_directions`` / ``initial.link_angular_velocities``.

Reproducibility: every sample is drawn up front in the parent, sample ``i`` from
``default_rng(SeedSequence(seed).spawn(n)[i])`` (parameters in table order), and validated there through
``with_overrides`` before anything runs; workers only simulate. Results are sorted by sample index, so the table
is the same whatever the number of workers or the engine (only ``wall_time_s`` differs), and sample ``i`` does not
depend on ``--samples``.

A dead worker process costs only its samples: they are retried once and then recorded as failed
(``termination = "worker_lost"``), and ``--resume DIR`` continues an interrupted campaign from the finished samples
in ``DIR``, giving the rows of an uninterrupted run (see docs/reliability.md).

Engines: ``"local"`` (a process pool, chunks of several samples per task) and ``"dask"`` (``dask.distributed``:
an existing scheduler, or a ``LocalCluster`` started in-process when no address is given).
"""

from .campaign import STREAM_SAMPLES, CampaignResult, default_chunk_size, run_campaign
from .output import read_samples, write_campaign
from .sampling import Samples, draw_indices, draw_sample, draw_samples, swing_overrides, validate_samples
from .spec import OUTCOME_COLUMNS, SWING_KEY, CampaignError, MonteCarloSpec, ParameterSpec, parse_montecarlo
from .worker import evaluate, run_sample

__all__ = ["OUTCOME_COLUMNS", "STREAM_SAMPLES", "SWING_KEY", "CampaignError", "CampaignResult", "MonteCarloSpec",
           "ParameterSpec", "Samples", "default_chunk_size", "draw_indices", "draw_sample", "draw_samples", "evaluate",
           "parse_montecarlo", "read_samples", "run_campaign", "run_sample", "swing_overrides", "validate_samples",
           "write_campaign"]
