"""The paper's temporally consistent pose tracker: a GTSAM factor graph per track on a fixed horizon.

Importing this package needs numpy, scipy, gtsam and pyyaml only (no MuJoCo, no OpenCV): a robot computer that
only tracks can use it. Conventions (see ``docs/conventions.md``): metres, radians, seconds; poses ``T_ab`` are
4x4 arrays mapping frame b to frame a; tangent vectors and 6x6 covariances are in GTSAM order ``[omega; v]``
(rotation first), expressed in the body frame of the pose they perturb (``T * Exp(xi)``).
"""

from tracker.config import TrackerConfig, load_config, load_preset, preset_names
from tracker.realtime import RealtimeTracker
from tracker.tracker import Tracker
from tracker.types import Detection, TrackState

__all__ = ["Detection", "RealtimeTracker", "TrackState", "Tracker", "TrackerConfig", "load_config", "load_preset",
           "preset_names"]

# What other packages may import from this one: the package itself (its __all__) and these modules
# (tests/test_public_surface.py holds every package to it).
PUBLIC = ("tracker.config", "tracker.covariance", "tracker.fit_covariance", "tracker.measurements",
          "tracker.motion_models", "tracker.offline", "tracker.output", "tracker.realtime", "tracker.tracker",
          "tracker.types")
