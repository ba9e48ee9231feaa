"""Per-camera 2D person tracker (paper Sec. III-C): CCD on an omega contour with a Kalman filter.

omega    -- the head-and-shoulders contour posed by s = (x, y, h, θ)
ccd      -- Contracting Curve Density fitting (eqs. 2–9) and the likelihood P(z | s)
kalman   -- Brownian (eq. 1) and constant-velocity Kalman filters (filterpy)
face     -- frontal-face re-detection (Viola–Jones) mapped to an omega pose
tracker  -- the pure per-frame pipeline combining them
sources  -- frame sources registered by type ("zenoh", "opencv")
service  -- the Zenoh service, one process per camera
"""
from .tracker import PersonTracker, TrackEstimate, TrackerSettings

__all__ = ["PersonTracker", "TrackEstimate", "TrackerSettings"]
