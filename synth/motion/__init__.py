"""Trajectories: camera paths (and, in later modules, object motion)."""
