"""A geometric PD controller written in Python: the README's "Bring your own controller" example.

Frames as in cablequad: inertial e3 points down; R maps body to inertial; Omega is in the body frame.
"""
import numpy as np

E3 = np.array([0.0, 0.0, 1.0])


class MyController:
    def __init__(self, params, k_x=4.0, k_v=3.0, k_R=0.3, k_W=0.06, x_d=(0.0, 0.0, 0.0)):
        self.m = params.mass + float(np.sum(params.link_masses))  # everything the thrust carries, kg
        self.g, self.J = params.gravity, np.asarray(params.inertia)
        self.k_x, self.k_v, self.k_R, self.k_W, self.x_d = k_x, k_v, k_R, k_W, np.asarray(x_d, float)

    def __call__(self, t, s):
        A = self.m * (-self.k_x * (s.x - self.x_d) - self.k_v * s.v - self.g * E3)  # wanted force -f R e3, N
        b3 = -A / np.linalg.norm(A)
        b2 = np.cross(b3, [1.0, 0.0, 0.0])
        b2 /= np.linalg.norm(b2)
        Rd = np.column_stack([np.cross(b2, b3), b2, b3])  # desired attitude, heading along e1
        E = Rd.T @ s.R - s.R.T @ Rd
        e_R = 0.5 * np.array([E[2, 1], E[0, 2], E[1, 0]])  # vee
        f = -A @ s.R[:, 2]  # thrust (N) along -R e3
        M = -self.k_R * e_R - self.k_W * s.Omega + np.cross(s.Omega, self.J @ s.Omega)  # N m, body frame
        return f, M
