"""Synthetic HOPE video datasets rendered with MuJoCo (the generator half)."""

# What other packages may import from this one: the names listed in synth.api
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("synth.api",)
