"""Muscle-tendon units: curves, compiled stiff and elastic solvers, stiffness, non-physical states."""
