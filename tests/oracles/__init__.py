"""Independent reference solutions (test oracles); they never import :mod:`hbis.engine`."""
