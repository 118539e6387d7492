"""State estimation from the simulated sensors, as the paper's Vicon and IMU threads do (Sec. 6).

:class:`ConstantVelocityKF`: a Kalman filter per axis on ``[p, dp/dt]`` with the white-acceleration model
(continuous power spectral density ``accel_psd``, m^2/s^3), position measurements of standard deviation
``meas_std`` (m) at their time stamps, and prediction to any later instant without changing the filter
(``predict(t)``: ``p + v (t - t_k)`` and ``v``). All axes share one 2x2 covariance (same noise on each), so the
update is cheap. Discrete process noise over ``dt``: ``q [[dt^3/3, dt^2/2], [dt^2/2, dt]]``.

:class:`MocapEstimator` (the Vicon thread, 30 Hz): one filter on the quadrotor position ``x`` (its velocity is
``v``), one on the cable vector ``r = x_L - x`` (payload minus quadrotor; measurement noise ``sqrt(2)`` times
the camera's, as both ends are noisy). At the control instant ``t``: ``q_1 = r/|r|``, and from ``dr/dt`` the link
velocity ``dq_1/dt = (I - q q^T) (dr/dt) / |r|`` and ``omega_1 = q_1 x dq_1/dt`` (tangent by construction).
Using ``|r|`` rather than the known ``l_1`` makes the estimate independent of the cable model.

The attitude is the IMU's estimate and ``Omega`` the gyro reading (bias not removed: the attitude integral term
``e_I`` absorbs a constant one), see :mod:`.sensors`.

Default process noise: ``accel_psd = 0.1 m^2/s^3`` for the quadrotor and ``link_accel_psd = 1 m^2/s^3`` for the
cable vector. With 1 mm noise at 30 Hz a velocity estimate is noise-limited (a plain difference has
``sqrt(2) 1 mm x 30 Hz = 4 cm/s`` noise), and a larger ``accel_psd`` follows manoeuvres faster but passes more
noise: the defaults balance the two in the closed-loop experiment. The velocity errors they give, and the scan of
``accel_psd`` they were chosen by, are in ``docs/measurements.md``.
"""

from __future__ import annotations

import numpy as np


class ConstantVelocityKF:
    """Constant-velocity Kalman filter on ``dim`` independent axes (see the module docstring).

    Parameters
    ----------
    dim : int, optional
        Number of axes.
    accel_psd : float, optional
        Power spectral density of the white acceleration driving the model, (m/s^2)^2/Hz.
    meas_std : float, optional
        Standard deviation of a position measurement, m.
    init_vel_std : float, optional
        Standard deviation of the velocity at the first measurement, m/s.
    """

    def __init__(self, dim: int = 3, accel_psd: float = 0.1, meas_std: float = 1e-3, init_vel_std: float = 1.0):
        self.dim, self.q, self.r = dim, float(accel_psd), float(meas_std) ** 2
        self.init_vel_var = init_vel_std ** 2
        self.t: float | None = None
        self.p = np.zeros(dim)
        self.v = np.zeros(dim)
        self.P = np.zeros((2, 2))

    @property
    def initialized(self) -> bool:
        """Whether a measurement has been incorporated."""
        return self.t is not None

    def update(self, t: float, z) -> None:
        """Incorporate a position measurement ``z`` taken at time ``t`` (time stamps must not decrease).

        Parameters
        ----------
        t : float
            Measurement time, s.
        z : array_like, shape (dim,)
            Measured position, m.

        Raises
        ------
        ValueError
            If ``t`` is before the previous measurement.
        """
        z = np.asarray(z, dtype=float)
        if self.t is None:
            self.t, self.p, self.v = t, z.copy(), np.zeros(self.dim)
            self.P = np.diag([self.r, self.init_vel_var])
            return
        dt = t - self.t
        if dt < 0:
            raise ValueError("measurement time stamps must not decrease")
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = self.q * np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])
        P = F @ self.P @ F.T + Q
        p = self.p + dt * self.v
        S = P[0, 0] + self.r
        K = P[:, 0] / S
        innov = z - p
        self.p = p + K[0] * innov
        self.v = self.v + K[1] * innov
        self.P = P - np.outer(K, P[0, :])
        self.P = 0.5 * (self.P + self.P.T)
        self.t = t

    def predict(self, t: float):
        """``(p, v)`` predicted to time ``t`` (the filter itself is unchanged).

        Parameters
        ----------
        t : float
            Time of the prediction, s.

        Returns
        -------
        p, v : numpy.ndarray, shape (dim,)
            Position (m) and velocity (m/s).

        Raises
        ------
        RuntimeError
            Before the first measurement.
        """
        if self.t is None:
            raise RuntimeError("no measurement yet")
        return self.p + (t - self.t) * self.v, self.v.copy()


class MocapEstimator:
    """The Vicon thread: quadrotor ``(x, v)`` and link ``(q_1, omega_1)`` from motion capture (module docstring).

    Parameters
    ----------
    meas_std : float, optional
        Standard deviation of a motion-capture position, m.
    accel_psd : float, optional
        Acceleration power spectral density of the quadrotor filter, (m/s^2)^2/Hz.
    link_accel_psd : float, optional
        Acceleration power spectral density of the payload-relative filter, (m/s^2)^2/Hz.
    """

    def __init__(self, meas_std: float = 1e-3, accel_psd: float = 0.1, link_accel_psd: float = 1.0):
        self.quad = ConstantVelocityKF(3, accel_psd, meas_std)
        self.cable = ConstantVelocityKF(3, link_accel_psd, np.sqrt(2.0) * meas_std)

    @property
    def initialized(self) -> bool:
        """Whether a motion-capture sample has been incorporated."""
        return self.quad.initialized

    def update(self, sample) -> None:
        """Filter one motion-capture sample at its time stamp.

        Parameters
        ----------
        sample : MocapSample
            Quadrotor and payload positions, m, inertial frame, measured at ``sample.t`` (s).
        """
        self.quad.update(sample.t, sample.x)
        self.cable.update(sample.t, np.asarray(sample.payload) - np.asarray(sample.x))

    def estimate(self, t: float):
        """``(x, v, q_1, omega_1)`` at time ``t``.

        Parameters
        ----------
        t : float
            The control instant, s.

        Returns
        -------
        x, v, q_1, omega_1 : numpy.ndarray, shape (3,)
            Quadrotor position (m) and velocity (m/s), the unit direction to the payload and its angular velocity
            (rad/s), all in the inertial frame (e3 down).

        Raises
        ------
        RuntimeError
            Before the first sample.
        """
        x, v = self.quad.predict(t)
        r, rd = self.cable.predict(t)
        L = np.linalg.norm(r)
        q = r / L
        qd = (rd - np.dot(q, rd) * q) / L
        return x, v, q, np.cross(q, qd)
