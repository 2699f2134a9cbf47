"""Constrained MPC depth and pitch autopilot for hover-capable AUVs (Steenson et al.)."""

__version__ = "0.1.0"
