"""Simulated sensors of the Sec. 6 set-up, seeded and reproducible (``numpy.random.default_rng(seed)``).

- :class:`MotionCapture` (Vicon): samples the quadrotor position ``x`` and the payload position
  ``x + l_1 q_1`` at ``rate_hz`` (default 30 Hz) with white Gaussian noise (``noise_std`` m per axis, default
  1 mm), delivers each sample ``latency_s`` later (default one 30 Hz period: Vicon processing and the XBee
  link), and drops a sample with probability ``dropout``. Every sample carries its *measurement* time stamp, so
  an estimator can predict it forward to the control instant.
- :class:`IMU` (3DM-GX3): a gyro ``Omega + b + n`` (constant bias ``b ~ N(0, gyro_bias_std^2)`` per axis drawn
  once, white noise ``n ~ N(0, gyro_noise_std^2)`` per sample) and an attitude estimate standing in for the IMU's
  on-board filter: the true ``R`` times a small random rotation ``exp(hat(delta))``, ``delta ~ N(0,
  attitude_std^2 I)`` per sample (white; default 0.5 deg, the order of the 3DM-GX3's static accuracy).

Sampling is on integer multiples of the integrator step: a sensor at ``rate_hz`` samples every
``round(1 / (rate_hz h))`` steps; latency is rounded to whole steps too (``delay_steps``), so time stamps are
exact multiples of ``h``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.geometry import so3_exp


def _every(rate_hz: float, h: float, name: str) -> int:
    k = int(round(1.0 / (rate_hz * h)))
    if k < 1 or abs(k * h * rate_hz - 1.0) > 1e-6:
        raise ValueError(f"{name}: the sample period 1/{rate_hz:g} s must be a multiple of the step {h:g} s")
    return k


@dataclass
class MocapSample:
    t: float  # s, measurement time
    t_delivered: float  # s, when the controller receives it
    x: np.ndarray  # (3,) quadrotor position, m
    payload: np.ndarray  # (3,) payload position, m


class MotionCapture:
    """Motion capture of the quadrotor and the payload (see the module docstring).

    Parameters
    ----------
    rate_hz : float, optional
        Sample rate, Hz.
    noise_std : float, optional
        Standard deviation of the white position noise, m, per inertial axis.
    latency_s : float, optional
        Delay from measurement to delivery, s (rounded to whole steps).
    dropout : float, optional
        Probability that a sample is lost, in [0, 1).
    h : float
        The plant's integration step, s; the sample period must be a whole number of steps.
    rng : numpy.random.Generator
        The source of every random draw (seeded by the caller, so runs are reproducible).

    Raises
    ------
    ValueError
        If ``dropout``, ``noise_std`` or ``latency_s`` is out of range, or the sample period is not a multiple of ``h``.
    """

    def __init__(self, rate_hz: float = 30.0, noise_std: float = 1e-3, latency_s: float = 1.0 / 30.0,
                 dropout: float = 0.0, *, h: float, rng: np.random.Generator):
        if not 0.0 <= dropout < 1.0:
            raise ValueError("dropout must be in [0, 1)")
        if noise_std < 0 or latency_s < 0:
            raise ValueError("noise_std and latency_s must be >= 0")
        self.rate_hz, self.noise_std, self.dropout, self.h, self.rng = rate_hz, noise_std, dropout, h, rng
        self.every = _every(rate_hz, h, "mocap rate_hz")
        self.delay_steps = int(round(latency_s / h))
        self._queue: list[tuple[int, MocapSample]] = []

    def observe(self, k: int, x, payload) -> None:
        """Called at every step ``k`` where the truth is available; samples when ``k`` is on the sensor's grid.

        Parameters
        ----------
        k : int
            Step index (time ``k h``).
        x : array_like, shape (3,)
            True quadrotor position, m, inertial frame (e3 down).
        payload : array_like, shape (3,)
            True payload position, m, inertial frame.
        """
        if k % self.every:
            return
        noise = self.rng.normal(0.0, self.noise_std, 6)
        dropped = self.rng.random() < self.dropout  # drawn every sample: the noise sequence does not depend on it
        if dropped:
            return
        t = k * self.h
        s = MocapSample(t=t, t_delivered=(k + self.delay_steps) * self.h, x=np.asarray(x, float) + noise[:3],
                        payload=np.asarray(payload, float) + noise[3:])
        self._queue.append((k + self.delay_steps, s))

    def deliver(self, k: int) -> list[MocapSample]:
        """Samples whose delivery time is at or before step ``k``, oldest first.

        Parameters
        ----------
        k : int
            Step index (time ``k h``).

        Returns
        -------
        list of MocapSample
            The samples delivered now; they leave the queue.
        """
        out = [s for kd, s in self._queue if kd <= k]
        self._queue = [(kd, s) for kd, s in self._queue if kd > k]
        return out


@dataclass
class ImuSample:
    t: float
    gyro: np.ndarray  # (3,) rad/s, body frame
    R: np.ndarray  # (3, 3) attitude estimate


class IMU:
    """Gyro with bias and noise, and a noisy attitude estimate (see the module docstring).

    Parameters
    ----------
    rate_hz : float, optional
        Sample rate, Hz.
    gyro_noise_std : float, optional
        Standard deviation of the white gyro noise, rad/s, per body axis.
    gyro_bias_std : float, optional
        Standard deviation of the constant gyro bias drawn at construction, rad/s.
    attitude_std_deg : float, optional
        Standard deviation of the attitude estimate's error rotation, deg, per body axis.
    h : float
        The plant's integration step, s; the sample period must be a whole number of steps.
    rng : numpy.random.Generator
        The source of every random draw (seeded by the caller, so runs are reproducible).
    """

    def __init__(self, rate_hz: float = 120.0, gyro_noise_std: float = 0.005, gyro_bias_std: float = 0.005,
                 attitude_std_deg: float = 0.5, *, h: float, rng: np.random.Generator):
        self.rate_hz, self.h, self.rng = rate_hz, h, rng
        self.every = _every(rate_hz, h, "imu rate_hz")
        self.gyro_noise_std = gyro_noise_std
        self.attitude_std = np.radians(attitude_std_deg)
        self.bias = rng.normal(0.0, gyro_bias_std, 3)
        self.last: ImuSample | None = None

    def observe(self, k: int, R, Omega) -> ImuSample | None:
        """Sample the gyro and the attitude estimate when step ``k`` is on the sensor's grid.

        Parameters
        ----------
        k : int
            Step index (time ``k h``).
        R : array_like, shape (3, 3)
            True attitude (body to inertial).
        Omega : array_like, shape (3,)
            True angular velocity, rad/s, body frame.

        Returns
        -------
        ImuSample or None
            The sample (also kept as ``last``), or ``None`` off the grid.
        """
        if k % self.every:
            return None
        gyro = np.asarray(Omega, float) + self.bias + self.rng.normal(0.0, self.gyro_noise_std, 3)
        Rm = np.asarray(R, float) @ so3_exp(self.rng.normal(0.0, self.attitude_std, 3))
        self.last = ImuSample(t=k * self.h, gyro=gyro, R=Rm)
        return self.last
