"""Launcher, parameter profiles, missions, MCAP recorder, replay and analysis of the VBS graph."""
