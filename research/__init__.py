"""The research harness: experiments, sensitivity and track-accuracy studies over the public APIs of synth,
tracker and poseeval. Not installed; run from the repository root (``python -m research``)."""
