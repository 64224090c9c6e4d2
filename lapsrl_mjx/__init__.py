"""LaPSRL on JAX/MJX: Langevin posterior sampling for RL, vmapped over seeds."""

__version__ = "0.1.0"
