# Per-frame pass-through: every valid input estimate is output unchanged with its own score.
method: passthrough
