"""Paths as curves: NURBS bases and their samples (`nurbs`), and a robot's path as control
points and a decision vector, the paper's encoding (`encoding`)."""
