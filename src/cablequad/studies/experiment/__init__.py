"""The paper's experiment (Sec. 6) emulated in software: Case I (quadrotor-only geometric PID) against Case II
(the proposed cable controller), on the 0.791 kg quadrotor with a 36 g payload on a 0.7 m cable.

The loop (:func:`run_experiment`) is what the vehicle's computer does, around a plant integrated by RKMK4:

- the plant (one rigid link as in the paper, or ``cable_links`` links: a flexible cable, while the controllers
  keep their one-link design model and see the quadrotor-to-payload chord) is driven by the thrusts the four
  rotors *produce* (:mod:`cablequad.simulation.rotors`, kind
  ``ROTOR_INPUT``: saturated commands through an exactly integrated first-order motor lag), integrated at
  ``h = 1/1200 s`` by the compiled loop of :func:`cablequad.simulation.loop.steps_for`, one control period at a time;
- the sensors (:mod:`.vehicle.sensors`) sample the truth on their own grids: motion capture (30 Hz, noise,
  latency, dropouts) and IMU (120 Hz: gyro with bias and noise, a noisy attitude estimate);
- the Vicon thread (:class:`.vehicle.MocapEstimator`) filters each delivered sample at its time stamp and
  predicts ``x, v, q_1, omega_1`` to the control instant;
- at 120 Hz the controller sees only the *estimated* state: its compiled law gives ``(f, M)``, its integral
  states take a forward-Euler step, and the allocation ``T = B^-1 [f; M]`` (saturated) is held for the period.

The estimator is initialised from one motion-capture sample at ``t = 0`` (as if it had been tracking before the
payload was released); the rotors start at the hover thrust ``M00 g / 4``, or at the flat thrusts on a reference.

Manoeuvre: hover at ``x_d`` with the payload released at rest from ``initial_swing_deg`` off vertical, then
piecewise-constant steps of ``x_d`` (written into the controller's ``cp`` at the switch time).

Or a payload reference (``[reference]``, the scenario's path kinds) instead of the manoeuvre: the run starts on it
(the plant's flat state at ``t = 0``, the rotors at its flat thrusts); Case II follows it with the flat feed-forward
tabulated at the control ticks, Case I has ``y(t) - L e3`` written into its set point at every tick; both
trajectories record ``payload_desired`` and ``x_desired``, and the metrics the payload's tracking error.
``[estimator] true_state = true`` hands the controllers the true state instead of the estimates.

:func:`load_experiment` reads ``scenarios/experiment.toml`` (its own tables, validated here; see that file);
:func:`run_cases` runs both cases; :func:`write_results` writes trajectories, figures (Figs. 5-6 style), the
viewer and ``summary.json``.
"""

from .config import ExperimentConfig, load_experiment, paper_vehicle
from .loop import ExperimentRun, run_cases, run_experiment
from .metrics import cable_deflection_deg, cable_direction, case_metrics, summary
from .output import figures, write_results

__all__ = ["ExperimentConfig", "ExperimentRun", "cable_deflection_deg", "cable_direction", "case_metrics", "figures",
           "load_experiment", "paper_vehicle", "run_cases", "run_experiment", "summary", "write_results"]
