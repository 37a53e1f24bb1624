"""Figures and reports people would rather see than read."""
