"""Heave, ballast tank, pump and valve physics of the VBS (paper eq. 1-20), the design report, and the plant node."""
