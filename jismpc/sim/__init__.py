"""Simulated loops: DART (paper Sect. VII), the ideal loop, the measured state and its CoM filter."""
