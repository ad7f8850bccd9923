"""Figures, tables and report pages.

Figures are :class:`matplotlib.figure.Figure` objects made without ``pyplot``, so that drawing
a report never selects or switches the matplotlib backend (a notebook keeps its own);
matplotlib is imported inside the plotting functions, not when a module is imported.
:mod:`hbis.reports.html` writes the self-contained ``index.html`` of a ``--report`` folder.
"""
