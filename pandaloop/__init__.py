"""Closed-loop robot control in simulation: the paper's Panda tracking experiment (``pandaloop run``)."""

# What other packages may import from this one: the run config and the run
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("pandaloop.config", "pandaloop.run")
