"""Telemetry reliability by characteristic functions (paper 001, Shmelev & Polozov).

Instead of filtering each telemetered parameter alone, a characteristic function
y(t) of several parameters whose value is known (or smooth) is computed and
screened; the arguments at the times it flags are invalidated.
"""
