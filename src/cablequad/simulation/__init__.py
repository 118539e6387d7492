"""Simulation: the Lie-group integrator, the loop, trajectories and their files."""
