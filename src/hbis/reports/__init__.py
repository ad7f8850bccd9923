"""Figures and tables (matplotlib is imported inside the plotting functions)."""
