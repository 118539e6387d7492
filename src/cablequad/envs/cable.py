"""The two environments of :mod:`cablequad.envs` and their common base, :class:`CableEnv`.

Frames and units are the project's (inertial frame with e3 pointing down, SI units, ``eqn:xddot``, ``eqn:Wdot``):
the payload is the last point mass, at ``y = x + sum_i l_i q_i``, with velocity ``y' = v + sum_i l_i omega_i x q_i``
(``eqn:qidot``).
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..control.geometric import Geometric
from ..control.objects import CompiledPolicy
from ..control.tracking import feedforward_table, nominal
from ..errors import ScenarioError
from ..model.flatness import Reference
from ..model.paths import Lissajous
from ..model.state import State
from ..scenario.load import load_scenario
from ..schema import input_error, path
from ..simulation.kinds import Horizon
from ..simulation.rotors import Rotors
from ..simulation.stepper import Simulator
from ..studies.campaigns import CampaignError, MonteCarloSpec, draw_sample, parse_montecarlo
from ._outcomes import assess, payload_into

E3 = np.array([0.0, 0.0, 1.0])
#: Reward weights (1/m^2, s^2/m^2, s^2/rad^2, 1): payload error, its rate, link rates, action change from hover.
W_ERROR, W_RATE, W_LINK_RATE, W_ACTION = 1.0, 0.1, 0.1, 0.01
#: Draws a tracking episode may refuse as infeasible before :meth:`PayloadTracking.reset` gives up.
MAX_DRAWS = 20
#: The scenario tables whose keys a ``[montecarlo]`` table may sample for an environment: the plant and the gains of
#: :meth:`CableEnv.baseline` (the initial state, the time limit and the step are the environment's).
RANDOMIZED_TABLES = ("vehicle", "cable", "environment", "controller")


def default_scenario() -> Path:
    """The shipped scenario of the paper's numerical example (5 links).

    Returns
    -------
    pathlib.Path
        ``cablequad/data/paper_5link.toml``.
    """
    return Path(str(resources.files("cablequad") / "data" / "paper_5link.toml"))


class CableEnv(gym.Env):
    """The common base: a scenario's plant on :class:`~cablequad.simulation.stepper.Simulator`, one action a ``dt``.

    Observation: a flat ``float32`` vector of ``18 + 6 n`` entries (``+ 6`` for tracking, see
    :class:`PayloadTracking`) in the layout of :mod:`cablequad.model.state`: ``x - x_d`` (m, inertial), ``v``
    (m/s), ``R`` flattened row-major (9, body to inertial), ``Omega`` (rad/s, body), ``q_i`` (n x 3, unit),
    ``omega_i`` (n x 3, rad/s, inertial). Bounds: ``[-1, 1]`` for the entries of ``R`` and ``q_i``, unbounded
    otherwise.

    Action: ``a`` in ``[-1, 1]^4`` (clipped). With ``action="wrench"`` (the default) it is mapped to the thrust
    ``f = (a_0 + 1) / 2 f_max`` (N, along ``-R e3``) with ``f_max = thrust_ratio`` times the hover thrust
    ``(m + sum m_i) g``, and the body moment ``M_j = a_j M_max`` (N m, body frame), held over ``dt``. With
    ``action="rotors"`` it is the four rotor thrust commands ``T_i = T_min + (a_i + 1) / 2 (T_max - T_min)`` (N,
    rotors 1..4 on +b1, +b2, -b1, -b2) of the rotor set ``rotors`` (:mod:`cablequad.simulation.rotors`: the
    paper's by default, ``T_min = 0``, ``T_max = 6 N``, a 20 ms motor lag), held over ``dt`` by
    :meth:`~cablequad.simulation.stepper.Simulator.step_rotors`: the produced thrusts follow the command through
    the lag, evaluated exactly at every integrator stage, and drive the plant by the wrench ``B T``
    (``thrust_ratio`` and ``moment_max`` are then unused). :meth:`action_of` is the inverse map of either (for
    rotors through the inverse allocation ``B^-1``), clipped.

    Reward per step: ``-dt (W_ERROR |e|^2 + W_RATE |e'|^2 + W_LINK_RATE sum_i |omega_i|^2
    + W_ACTION |a - a_hover|^2)`` with the payload error ``e`` and its rate ``e'`` of the task, the weights
    ``1, 0.1, 0.1, 0.01`` (module constants) and ``a_hover`` the action of the hover thrust and no moment; minus
    ``crash_penalty`` on termination.

    Domain randomisation: when the scenario has a ``[montecarlo]`` table (the distributions of
    :mod:`cablequad.studies.campaigns`, parsed by :func:`~cablequad.studies.campaigns.parse_montecarlo`), every
    :meth:`reset` draws one sample of them with ``self.np_random`` (so ``reset(seed=s)`` gives the same plant, bit
    for bit) and flies the plant of ``base_scenario.with_overrides(**sample)`` for the episode. Keys of
    ``[vehicle]``, ``[cable]``, ``[environment]`` (masses, inertia, lengths, gravity, disturbances) and
    ``[controller]`` (the gains of :meth:`baseline`; for :class:`SwingDamping` also ``position_desired``) apply;
    any other key (``initial.*``, ``initial.swing_angle_deg`` included, ``simulation.*``, ``reference.*``) is
    refused at construction, as the episode's initial state, length and step are the environment's. The action
    map keeps the base scenario's ``f_max``; ``a_hover`` of the reward is the drawn plant's hover action.

    Termination: the state became non-finite, a link is 90 deg or more from e3 (``q_i . e3 <= 0``), the body's
    thrust axis ``R e3`` is ``max_tilt`` or more from e3, or the quadrotor is more than ``box`` from ``x_d`` along
    an axis. Truncation: ``time_limit`` reached.

    Parameters
    ----------
    scenario : str, os.PathLike or cablequad.scenario.Scenario, optional
        The model (any ``n``) and the integrator step; default the paper's 5-link chain
        (:func:`default_scenario`). Its initial state and simulation length are not used.
    dt : float, optional
        Action period (s), a whole number of integrator steps.
    time_limit : float, optional
        Episode length (s).
    step : float, optional
        Integrator step (s); default the scenario's ``simulation.step``.
    thrust_ratio : float, optional
        ``f_max`` over the hover thrust.
    moment_max : float, optional
        ``M_max`` (N m), per body axis.
    max_tilt : float, optional
        Largest angle of the thrust axis from e3 (deg).
    box : float, optional
        Half side of the box about ``x_d`` the quadrotor must stay in (m).
    crash_penalty : float, optional
        Subtracted from the reward of a terminating step.
    randomize : bool, optional
        Draw the plant of each episode from the scenario's ``[montecarlo]`` table; default: when the table exists.
        ``False`` flies the base scenario always; ``True`` without the table is an error.
    action : {"wrench", "rotors"}, optional
        The action map: normalised thrust and body moments, or the four rotor thrusts.
    rotors : cablequad.simulation.rotors.Rotors, optional
        The rotor set of ``action="rotors"``; default the paper's (``Rotors()``).

    Attributes
    ----------
    base_scenario : cablequad.scenario.Scenario
        The scenario given (the one every sample overrides).
    scenario : cablequad.scenario.Scenario
        The episode's scenario: ``base_scenario``, or its drawn sample when randomising.
    params : cablequad.model.params.Params
        ``scenario.params``, the plant flown by :attr:`sim`.
    randomization : MonteCarloSpec or None
        The checked ``[montecarlo]`` distributions, or None when not randomising.

    Raises
    ------
    cablequad.studies.campaigns.CampaignError
        A ``[montecarlo]`` table that does not fit the scenario, or one sampling a key outside
        :data:`RANDOMIZED_TABLES` (one line naming ``scenario.montecarlo.parameters["<key>"]``).
    ValueError
        An ``action`` other than ``"wrench"`` or ``"rotors"``.
    """

    metadata = {"render_modes": [], "render_fps": 100}

    def __init__(self, scenario=None, *, dt: float = 0.01, time_limit: float = 10.0, step: float | None = None,
                 thrust_ratio: float = 2.0, moment_max: float = 0.5, max_tilt: float = 80.0, box: float = 3.0,
                 crash_penalty: float = 10.0, randomize: bool | None = None, action: str = "wrench",
                 rotors: Rotors | None = None):
        if action not in ("wrench", "rotors"):
            raise ValueError(f"action must be 'wrench' or 'rotors', not {action!r}")
        self.action = action
        self.rotors = Rotors() if rotors is None else rotors
        self._T_min, self._T_span = self.rotors.thrust_min, self.rotors.thrust_max - self.rotors.thrust_min
        scenario = _scenario_of(scenario)
        self.base_scenario = scenario
        self.randomization = _randomization(scenario, randomize)
        self.n = scenario.params.n
        self._step = scenario.simulation.step if step is None else step
        self.dt = float(dt)
        self.max_steps = int(round(time_limit / self.dt))
        self.f_max = thrust_ratio * scenario.params.hover_thrust
        self.moment_max = float(moment_max)
        self.cos_tilt = float(np.cos(np.radians(max_tilt)))
        self.box, self.crash_penalty = float(box), float(crash_penalty)
        self.x_d = np.zeros(3)
        self._use(scenario)
        self.sim = self._simulator()
        self.sim.steps_in(self.dt)  # refuse a dt that is not a whole number of steps
        size = 18 + 6 * self.n + self.extra_size
        high = np.full(size, np.inf, dtype=np.float32)
        high[6:15] = 1.0
        high[18:18 + 3 * self.n] = 1.0
        self._high = high
        self._rules = np.array([self.dt, self.cos_tilt, self.box, self.crash_penalty, self.max_steps, W_ERROR, W_RATE,
                                W_LINK_RATE, W_ACTION])  # in the order of cablequad.envs._outcomes
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)
        self._k = 0
        self._goals = np.zeros((1, 3, 3))  # the task's (x_d, y_d, y_d') per action; each reset draws its own

    def _use(self, scenario) -> None:
        """Fly ``scenario``'s plant from now on (the base scenario's, or an episode's draw)."""
        self.scenario, self.params = scenario, scenario.params
        self.lengths = np.asarray(self.params.link_lengths, dtype=float)
        self.a_hover = self.action_of(self.params.hover_thrust, np.zeros(3))

    def _simulator(self) -> Simulator:
        """A simulator of the episode's plant."""
        return Simulator.of(self.params, self.scenario.initial, self._step, self.scenario.simulation.on_slack,
                            rotors=self.rotors)

    extra_size = 0  # observation entries after the state's

    def action_of(self, f: float, M) -> np.ndarray:
        """The action that applies thrust ``f`` and moment ``M`` (the inverse of the action map, clipped).

        With ``action="rotors"``: the rotor commands ``B^-1 [f; M]`` as an action (the rotors then produce
        ``(f, M)`` after their lag, where no command is clipped).

        Parameters
        ----------
        f : float
            Thrust (N).
        M : array_like, shape (3,)
            Body moment (N m).

        Returns
        -------
        ndarray, shape (4,)
            ``float32`` action in ``[-1, 1]^4``.
        """
        if self.action == "rotors":
            a = 2.0 * (self.rotors.allocate(f, M) - self._T_min) / self._T_span - 1.0
        else:
            a = np.concatenate([[2.0 * f / self.f_max - 1.0], np.asarray(M, dtype=float) / self.moment_max])
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def payload(self, state: State) -> tuple[np.ndarray, np.ndarray]:
        """The payload's position and velocity.

        Parameters
        ----------
        state : State
            The plant's state.

        Returns
        -------
        tuple of ndarray
            ``y = x + sum_i l_i q_i`` (m) and ``y' = v + sum_i l_i omega_i x q_i`` (m/s), inertial frame.
        """
        out = np.empty(6)
        payload_into(state.pack(), self.n, self.lengths, out)
        return out[:3], out[3:]

    def _assess(self, Y, lengths, goals, k, a, a_hover, finite):
        """The outcomes of a step for lanes of flat states ``Y`` (B, 18 + 6 n) with the lanes' link lengths
        (B, n), goal tables (B, T, 3, 3), action counts (B,), clipped actions (B, 4), hover actions (B, 4, float32)
        and finiteness (B,): ``(observations, rewards, terminated, truncated, |e|)``
        (:func:`cablequad.envs._outcomes.assess`, the one definition of the class docstring's arithmetic)."""
        B = Y.shape[0]
        obs = np.empty((B, self._high.size), dtype=np.float32)
        reward, error = np.empty(B), np.empty(B)
        terminated, truncated = np.empty(B, dtype=np.bool_), np.empty(B, dtype=np.bool_)
        assess(Y, self.n, lengths, goals, k, a, a_hover, finite, self._rules, self._high, self.extra_size > 0, obs,
               reward, terminated, truncated, error)
        return obs, reward, terminated, truncated, error

    def _wrench(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The thrust ``f`` (N) and body moment ``M`` (N m) of clipped wrench actions ``a`` (..., 4)."""
        return 0.5 * (a[..., 0] + 1.0) * self.f_max, a[..., 1:] * self.moment_max

    def _commands(self, a: np.ndarray) -> np.ndarray:
        """The rotor thrust commands ``T`` (N) of clipped rotor actions ``a`` (..., 4)."""
        return self._T_min + 0.5 * (a + 1.0) * self._T_span

    def _start(self) -> tuple[State, np.ndarray]:  # pragma: no cover - every task overrides it
        """Draw the episode (with ``self.np_random``): its initial state and its goals ``(x_d, y_d, y_d')`` at
        each action (T, 3, 3), ``T = 1`` for goals that do not move."""
        raise NotImplementedError

    def _begin(self, seed: int | None) -> tuple[State, dict | None]:
        """Draw an episode (the plant first when randomising, then the task's start and goals): its initial
        state and the drawn sample (None when not randomising). The single environment's :meth:`reset` and each
        lane of :class:`cablequad.envs.vector.CableVectorEnv` start their episodes with it."""
        super().reset(seed=seed)
        sample = None
        if self.randomization is not None:
            sample, overrides = draw_sample(self.randomization, self.np_random, self.n)
            self._use(self.base_scenario.with_overrides(**overrides))
        self._k = 0
        start, self._goals = self._start()
        return start, sample

    def _aim(self, k: int) -> None:
        """Make :attr:`x_d` the goal's at action ``k`` (the set point of :meth:`baseline`)."""
        self.x_d = self._goals[min(k, len(self._goals) - 1), 0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode drawn with ``self.np_random`` (seeded by ``seed``).

        The plant is drawn first (when randomising), then the task's start.

        Parameters
        ----------
        seed : int, optional
            Seed of the episode's draws (the same seed gives the same episode).
        options : dict, optional
            Not used.

        Returns
        -------
        tuple of (ndarray, dict)
            The observation and ``info`` (``t``, s; ``payload_error``, m; when randomising ``sample``: the drawn
            value of each sampled key, in its unit).
        """
        start, sample = self._begin(seed)
        if sample is not None:
            self.sim = self._simulator()
        state = self.sim.reset(start)
        self._aim(0)
        obs, *_, error = self._assess(state.pack()[None], self.lengths[None], self._goals[None], np.zeros(1, np.int64),
                                      self.a_hover[None].astype(float), self.a_hover[None], np.ones(1, np.bool_))
        info: dict = {"t": 0.0, "payload_error": float(error[0])}
        if sample is not None:
            info["sample"] = sample
        return obs[0], info

    def step(self, action):
        """Apply ``action`` over ``dt``.

        Parameters
        ----------
        action : array_like, shape (4,)
            Normalised thrust and body moments, or rotor thrusts (see the class docstring), clipped to
            ``[-1, 1]``.

        Returns
        -------
        tuple
            ``(observation, reward, terminated, truncated, info)`` (see the class docstring); ``info`` has ``t``
            (s) and ``payload_error`` (m).
        """
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        try:
            if self.action == "rotors":
                self.sim.step_rotors(self._commands(a), self.dt)
            else:
                f, M = self._wrench(a)
                self.sim.step(float(f), M, self.dt)
            finite = True
        except FloatingPointError:
            finite = False
        self._k += 1
        self._aim(self._k)
        obs, reward, terminated, truncated, error = self._assess(
            self.sim.state.pack()[None], self.lengths[None], self._goals[None], np.full(1, self._k), a[None],
            self.a_hover[None], np.full(1, finite))
        info = {"t": self.sim.t, "payload_error": float(error[0])}
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def baseline(self) -> CompiledPolicy:
        """The scenario's geometric controller for this episode, as a Python object.

        A scenario whose controller is not ``geometric`` gets the paper's gains for n = 5 and ``gains = "lqr"``
        (designed on the episode's own model) for any other n.

        Call it after :meth:`reset`; its ``(f, M)`` at ``(env.sim.t, env.sim.state)`` become an action through
        :meth:`action_of`.

        Returns
        -------
        CompiledPolicy
            Sampled at ``1 / dt``, reset.
        """
        policy = CompiledPolicy(self.params, self._baseline_config(), self._horizon())
        policy.reset(self.sim.state)
        return policy

    def _baseline_config(self):
        # the paper's link gains are five numbers (n = 5); any other chain gets the LQR design of its own model
        default = Geometric() if self.n == 5 else Geometric(gains="lqr")
        config = self.scenario.controller if isinstance(self.scenario.controller, Geometric) else default
        return config.model_copy(update={"rate": 1.0 / self.dt, "position_desired": tuple(self.x_d)})

    def _horizon(self) -> Horizon | None:
        return None


class SwingDamping(CableEnv):
    """``cablequad/SwingDamping-v0``: bring a payload released at a random swing to rest below the set point.

    Each episode (drawn with ``self.np_random``) starts at rest (``v = 0``, ``R = I``, ``Omega = 0``,
    ``omega_i = 0``) with the quadrotor at ``x_d + U[-0.5, 0.5]^3`` m and the cable straight at a swing angle
    ``U[0, max_swing]`` from e3 in a uniformly random vertical plane. The set point ``x_d`` is the scenario's
    controller ``position_desired`` (else 0); the target of the payload is ``x_d + L e3`` (``L = sum l_i``), at
    rest. Observation, action, reward, termination and truncation: :class:`CableEnv`, with the payload error
    ``e = y - (x_d + L e3)`` and ``e' = y'``.

    Parameters
    ----------
    scenario : str, os.PathLike or cablequad.scenario.Scenario, optional
        The model (default the paper's 5-link chain).
    max_swing : float, optional
        Largest initial swing angle (deg), below 90.
    **options
        The keyword arguments of :class:`CableEnv`.

    Notes
    -----
    With a ``[montecarlo]`` table each episode's plant is drawn first (:class:`CableEnv`), and ``x_d`` and the
    target follow the drawn ``controller.position_desired`` and link lengths.
    """

    def __init__(self, scenario=None, *, max_swing: float = 60.0, **options):
        super().__init__(scenario, **options)
        self.max_swing = float(max_swing)

    def _use(self, scenario) -> None:
        super()._use(scenario)
        xd = getattr(scenario.controller, "position_desired", None)
        self.x_d = np.zeros(3) if xd is None else np.asarray(xd, dtype=float)
        self._y_d = self.x_d + self.lengths.sum() * E3

    def _start(self) -> tuple[State, np.ndarray]:
        rng = self.np_random
        x = self.x_d + rng.uniform(-0.5, 0.5, 3)
        theta = np.radians(rng.uniform(0.0, self.max_swing))
        phi = rng.uniform(0.0, 2.0 * np.pi)
        q = np.array([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        zeros = np.zeros(3)
        start = State(x=x, v=zeros, R=np.eye(3), Omega=zeros, q=np.tile(q, (self.n, 1)), omega=np.zeros((self.n, 3)))
        return start, np.stack([self.x_d, self._y_d, zeros])[None]


class PayloadTracking(CableEnv):
    """``cablequad/PayloadTracking-v0``: the payload follows a random feasible Lissajous figure.

    Each episode draws (with ``self.np_random``) a :class:`~cablequad.model.paths.Lissajous` about the origin:
    amplitudes ``U[0.2, 1]`` m on e1, e2 and ``U[0, 0.2]`` m on e3, angular frequencies ``U[0.3, 1]`` rad/s,
    phases ``U[0, 2 pi]``. A draw the flat map refuses (a slack link, a non-positive thrust, a link beyond 90 deg:
    :func:`cablequad.control.tracking.feedforward_table` on the disturbance-free model) is drawn again. The
    episode starts at rest with the cable hanging along e3 and the payload at the path's start.

    Observation: :class:`CableEnv`'s, with ``x_d = y_d(t) - L e3`` (the point the cable's length above the
    reference), then the payload error ``e = y - y_d(t)`` (3, m) and the reference's velocity ``y_d'(t)`` (3,
    m/s). Reward: :class:`CableEnv`'s with ``e`` and ``e' = y' - y_d'(t)``.

    Parameters
    ----------
    scenario : str, os.PathLike or cablequad.scenario.Scenario, optional
        The model (default the paper's 5-link chain).
    **options
        The keyword arguments of :class:`CableEnv`.

    Notes
    -----
    With a ``[montecarlo]`` table each episode's plant is drawn first (:class:`CableEnv`); the reference is then
    drawn feasible for the drawn plant.
    """

    extra_size = 6

    def __init__(self, scenario=None, **options):
        super().__init__(scenario, **options)
        self.reference: Reference | None = None

    def _use(self, scenario) -> None:
        super()._use(scenario)
        self._nominal = nominal(self.params)

    def _draw(self) -> Reference:
        rng = self.np_random
        for _ in range(MAX_DRAWS):
            path = Lissajous(amplitude=(*rng.uniform(0.2, 1.0, 2), rng.uniform(0.0, 0.2)),
                             angular_frequency=tuple(rng.uniform(0.3, 1.0, 3)),
                             phase=tuple(rng.uniform(0.0, 2.0 * np.pi, 3)))
            reference = Reference.bind(path, self.n)
            try:
                feedforward_table(self._nominal, reference, self.max_steps * self.dt, self.dt, feedforward=False,
                                  max_link_angle=90.0)
            except ScenarioError:
                continue
            return reference
        raise RuntimeError(f"no feasible Lissajous figure in {MAX_DRAWS} draws")

    def _start(self) -> tuple[State, np.ndarray]:
        self.reference = self._draw()
        times = np.arange(self.max_steps + 1) * self.dt
        y_d, yd_dot = self.reference.curve(times, 1)  # (T, 3) each
        x_d = y_d - self.lengths.sum() * E3
        return State.hanging(self.n, x=x_d[0]), np.stack([x_d, y_d, yd_dot], axis=1)

    def _horizon(self) -> Horizon:
        return Horizon(duration=self.max_steps * self.dt, step=self.sim.h, reference=self.reference)


def _scenario_of(scenario=None):
    """The scenario an environment flies: a file loaded, a loaded scenario as it is, None the default one."""
    if scenario is None or isinstance(scenario, (str, os.PathLike)):
        return load_scenario(default_scenario() if scenario is None else scenario)
    return scenario


def _randomization(scenario, randomize: bool | None) -> MonteCarloSpec | None:
    """The scenario's ``[montecarlo]`` distributions an environment draws each episode from, or None."""
    if randomize is False or (randomize is None and not scenario.raw.get("montecarlo")):
        return None
    if not scenario.raw.get("montecarlo"):
        raise input_error("scenario.montecarlo", "missing; randomize=True needs the distributions to draw from",
                          scenario.source, CampaignError)
    spec = parse_montecarlo(scenario)
    for p in spec.parameters:
        if p.key.split(".")[0] not in RANDOMIZED_TABLES:
            raise input_error(path("scenario.montecarlo.parameters", (p.key,)),
                              "is not sampled by an environment, which draws the initial state and sets the "
                              "episode's length and step itself; sample keys of "
                              + ", ".join(f"[{t}]" for t in RANDOMIZED_TABLES), scenario.source, CampaignError)
    return spec
