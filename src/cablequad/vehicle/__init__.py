"""The experimental vehicle of Sec. 6 in software: rotors (allocation, limits, motor lag), sensors (motion
capture, IMU) and estimators (the Vicon thread's velocity filter). The closed loop that ties them together is
:mod:`cablequad.studies.experiment`."""

from .estimators import ConstantVelocityKF, MocapEstimator
from .rotors import Rotors, allocation_inverse, allocation_matrix
from .sensors import IMU, MotionCapture

__all__ = ["IMU", "ConstantVelocityKF", "MocapEstimator", "MotionCapture", "Rotors", "allocation_inverse",
           "allocation_matrix"]
