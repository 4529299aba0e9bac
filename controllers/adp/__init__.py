"""Adaptive dynamic programming (SPEC §4): value and policy iteration, Q-learning, integral
RL and H-infinity games for linear plants, and NN value functions for nonlinear ones.

Shared pieces are in :mod:`controllers.adp.basis` (quadratic bases, least squares, RLS,
iterate histories); each algorithm family has its own module.
"""
