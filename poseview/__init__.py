"""Viewing: rerun recordings of a scene (recording), MP4 videos (video) and pictures drawn on the frames or
plotted from them (overlays). Imported only by the commands that view; rerun, OpenCV and matplotlib load on
first use."""

# What other packages may import from this one: every module: the viewing room is there to be used
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("poseview.*",)
