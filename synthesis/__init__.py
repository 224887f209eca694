"""Generic tuning and robustness-analysis tools (structured H-infinity, margins, mu).

Nothing in this package imports :mod:`vegasim`: it works on any ``control.StateSpace``.
"""
