"""Robustness studies: Monte Carlo trials of the control laws against drawn plants (docs/robustness.md)."""
