"""Closed-loop robot control in simulation: the paper's Panda tracking experiment (``pandaloop run``)."""
