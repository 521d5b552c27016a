"""Offline evaluation (pure core).

The EPA cycle, the Table 1 optimization, the paper's figures and ``rbla_design``.
"""
