"""The model of Prop. 1: parameters, state on SE(3) x (S^2)^n, geometry, equations of motion, linearization."""
