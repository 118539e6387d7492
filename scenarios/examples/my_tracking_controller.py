"""A tracking controller written in Python: the scenario's [reference] with the flat state of
cablequad.flatness.Reference.at as feed-forward, and PD feedback on the quadrotor's position and attitude.

Frames as in cablequad: inertial e3 points down; R maps body to inertial; Omega is in the body frame.
"""
import numpy as np


def vee(S):
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


class Tracker:
    def __init__(self, params, reference, k_x=6.0, k_v=4.0, k_R=2.0, k_W=0.2):
        # the feed-forward on the disturbance-free model, as the built-in tracking laws design theirs
        self.model = params.with_(force_disturbance=np.zeros(3), moment_disturbance=np.zeros(3))
        self.reference, self.m = reference, params.mass + float(np.sum(params.link_masses))  # kg carried
        self.k_x, self.k_v, self.k_R, self.k_W = k_x, k_v, k_R, k_W

    def __call__(self, t, s):
        d = self.reference.at(t, self.model)  # x_d, v_d, R_d, Omega_d, q_d, omega_d (d.state); f_d, M_d
        A = -d.thrust * d.state.R[:, 2] - self.m * (self.k_x * (s.x - d.state.x) + self.k_v * (s.v - d.state.v))
        b3 = -A / np.linalg.norm(A)  # the thrust axis that gives the force A = -f R e3 (N)
        b2 = np.cross(b3, d.state.R[:, 0])
        b2 /= np.linalg.norm(b2)
        Rc = np.column_stack([np.cross(b2, b3), b2, b3])  # R_d turned to that axis, its heading kept
        e_R = 0.5 * vee(Rc.T @ s.R - s.R.T @ Rc)
        e_W = s.Omega - s.R.T @ Rc @ d.state.Omega
        return -A @ s.R[:, 2], d.moment - self.k_R * e_R - self.k_W * e_W  # f (N), M (N m, body frame)
