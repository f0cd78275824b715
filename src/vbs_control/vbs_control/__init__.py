"""Depth estimation and control of the VBS, the time-optimal bound and run metrics; the depth controller node."""
