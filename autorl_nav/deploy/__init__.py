"""Deployment: trained policies driving a real robot, with NumPy only (no JAX, no Optuna at import)."""
