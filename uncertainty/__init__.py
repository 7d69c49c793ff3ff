"""Uncertainty of a calibration: Laplace approximation, Cramér–Rao bound, posterior, budgets.

The posterior is sampled with emcee; the accuracy budgets combine it with the tracker's error.
"""
