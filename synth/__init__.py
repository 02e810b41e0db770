"""Synthetic HOPE video datasets rendered with MuJoCo (the generator half)."""
