"""Viewing: rerun recordings of a scene (recording), MP4 videos (video) and pictures drawn on the frames or
plotted from them (overlays). Imported only by the commands that view; rerun, OpenCV and matplotlib load on
first use."""
