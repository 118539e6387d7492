"""The built-in compiled controllers as Python objects: ``reset(state)`` and ``__call__(t, state) -> (f, M)``.

:class:`CompiledPolicy` wraps a controller configuration (e.g. :class:`~cablequad.control.Geometric`) and evaluates
its compiled law through :func:`~cablequad.simulation.kinds.control_law` on a
:class:`~cablequad.model.state.State`: the form of a controller written in Python
(:mod:`cablequad.control.python`), so that a built-in law can be wrapped, compared, distilled, or flown by
:class:`~cablequad.simulation.stepper.Simulator` and the environments of :mod:`cablequad.envs`.

The law's internal states ``z`` (the integral terms ``e_x``, ``e_I`` of ``eqn:integralterm``) are integrated by the
object between calls, by forward Euler over the time since the last call, as the simulation loop's zero-order
hold does (:func:`cablequad.simulation.loop.steps_for`): a call at ``t_k`` first sets
``z += (t_k - t_{k-1}) zdot_{k-1}``, then evaluates the law on ``z``.

A reference: ``reference=`` (a bound :class:`cablequad.flatness.Reference`, as the python kind passes it to a
scenario's controller object) makes a tracking kind follow it, with the feed-forward table of
:mod:`cablequad.control.tracking` at the configuration's sample times ``k / rate`` (a ``rate`` is then required:
the times the object will be called at, so that it reads the table's nodes as the compiled kind does). The table
covers ``[0, 10 s]`` first and is rebuilt twice as long whenever a call goes past its end.

One difference from a compiled kind with a ``rate``: the compiled loop holds the inertial force vector
``-f R e3`` between samples, while the python kind and the simulator hold the magnitude ``f`` along the current
``-R e3`` (a rotor's thrust turns with the body). The inputs at each sample are the same; the trajectories
between samples differ by the turn of the body over a sample period.
"""

from __future__ import annotations

import numpy as np

from ..model.dynamics.fast import pack_params
from ..simulation.kinds import DIAG_SIZE, Horizon, compile_controller, config_classes, control_law

#: The span (s) of a reference's first feed-forward table (module docstring).
REFERENCE_WINDOW = 10.0


class CompiledPolicy:
    """A built-in controller as a Python object: ``policy(t, state) -> (f, M)``.

    Parameters
    ----------
    params : cablequad.model.params.Params
        The model the law is designed for.
    config : ControllerConfig, optional
        The controller's configuration (e.g. :class:`~cablequad.control.Geometric`); default: the keys of a
        ``[controller]`` table in ``table``.
    horizon : cablequad.simulation.kinds.Horizon, optional
        The run's times and reference, for a law that follows a reference; default none.
    reference : cablequad.flatness.Reference, optional
        A payload reference to follow over any time span (module docstring); not with ``horizon``.
    **table
        The keys of a ``[controller]`` table (``kind`` default ``"geometric"``) when ``config`` is not given: so
        that ``object = "cablequad.control.objects:CompiledPolicy"`` with ``[controller.options]`` flies a
        built-in law through the python kind.

    Raises
    ------
    ValueError
        If ``config`` and ``table`` are both given, or ``horizon`` and ``reference``; if the law drives the
        simplified model (its force ``u``, ``eqn:xddot_sim``, is not a thrust along the body axis); or if a
        ``reference`` is given to a configuration without a ``rate``.

    Notes
    -----
    :meth:`__call__` raises :class:`RuntimeError` with the kind's text when the law leaves its domain (e.g. a link
    beyond the controller's ``max_link_angle``).

    Examples
    --------
    >>> import cablequad
    >>> from cablequad.control.objects import CompiledPolicy
    >>> scenario = cablequad.load_scenario("scenarios/single_pendulum.toml")
    >>> policy = CompiledPolicy(scenario.params, cablequad.Geometric())
    >>> policy.reset(scenario.initial)
    >>> f, M = policy(0.0, scenario.initial)
    >>> M.shape
    (3,)
    """

    def __init__(self, params, config=None, horizon: Horizon | None = None, reference=None, **table):
        if config is not None and table:
            raise ValueError("give a configuration or the keys of a [controller] table, not both")
        if horizon is not None and reference is not None:
            raise ValueError("give a horizon or a reference, not both")
        if config is None:
            kind = table.pop("kind", "geometric")
            config = config_classes()[kind](**table)
        if reference is not None and getattr(config, "rate", None) is None:
            raise ValueError(f"following a reference, controller kind {config.kind!r} needs the rate it is called "
                             "at (set its 'rate', Hz)")
        self.config, self._params, self._reference = config, params, reference
        self._until = 0.0  # the end of the reference's table (s)
        if reference is not None:
            horizon = self._window(REFERENCE_WINDOW)
        self.compiled = compile_controller(config, params, horizon)
        if self.compiled.simplified:
            raise ValueError(f"controller kind {config.kind!r} drives the simplified model (a force u, not a thrust "
                             "along -R e3): it has no (f, M) form")
        self._P = pack_params(params)
        self._n = params.n
        self._ws = self.compiled.scratch()
        self._zdot = np.zeros(max(self.compiled.nz, 1))
        self._Fth = np.empty(3)
        self._M = np.empty(3)
        self.diag = np.full(DIAG_SIZE, np.nan)
        self.z = np.array(self.compiled.z0, dtype=float)
        self._t_last: float | None = None

    def _window(self, until: float) -> Horizon:
        """The horizon of a table of the reference over ``[0, until]`` (s)."""
        self._until = until
        return Horizon(duration=until, step=1.0 / self.config.rate, reference=self._reference)

    def reset(self, state=None) -> None:
        """Start again: the internal states back to their initial values, no call yet.

        Parameters
        ----------
        state : cablequad.model.state.State, optional
            The initial state (unused: the built-in laws start their integrals at zero whatever the state).
        """
        self.z = np.array(self.compiled.z0, dtype=float)
        self._zdot[:] = 0.0
        self._t_last = None

    def __call__(self, t: float, state) -> tuple[float, np.ndarray]:
        """The law's inputs at time ``t`` in ``state``, after integrating ``z`` since the last call.

        Parameters
        ----------
        t : float
            Time (s), not before the last call's.
        state : cablequad.model.state.State
            The plant's state (SI units, e3 down).

        Returns
        -------
        tuple of (float, ndarray)
            ``(f, M)``: the thrust magnitude (N, along ``-R e3``, ``eqn:xddot``) and the body moment (N m, body
            frame, ``eqn:Wdot``).

        Raises
        ------
        RuntimeError
            If the law leaves its domain (the kind's status text, with the time).
        ValueError
            If ``t`` is before the last call's time.
        """
        if self._t_last is not None:
            dt = t - self._t_last
            if dt < 0:
                raise ValueError(f"t = {t!r} s is before the last call's {self._t_last!r} s")
            self.z += dt * self._zdot[:self.z.size]
        if self._reference is not None and t > self._until:
            self.compiled = compile_controller(self.config, self._params, self._window(max(2.0 * self._until, t)))
        ctrl = self.compiled
        status, f = control_law(ctrl.kind, ctrl.cp, float(t), state.pack(), self.z, self._P, self._n, self._zdot,
                                self._Fth, self._M, self.diag, self._ws)
        if status != 0:
            raise RuntimeError(f"{ctrl.record.message(status)} at t = {t:.6g} s")
        self._t_last = float(t)
        return float(f), self._M.copy()
