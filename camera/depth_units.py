"""Depth images in millimetres: the unit the OAK's StereoDepth streams, ``--save-depth`` writes and a
recording's ``depth/`` folder holds (16-bit, millimetres, 0 = unknown).

One conversion each way, so the depth a live frame carried and the depth a replay reads back from
its PNG are the same float32 array, bit for bit.
"""

from __future__ import annotations

import numpy as np

#: StereoDepth's ``depth`` output is uint16 millimetres, 0 = unknown (Luxonis, "StereoDepth" node docs:
#: "depth output is U16 (in millimeters)")
DEPTH_UNIT_M = 0.001
#: 16-bit millimetres cannot hold more than 65.535 m; farther depth is written as unknown (0)
DEPTH_PNG_MAX_MM = 65535


def mm16_to_depth_m(depth_mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres -> float32 metres (0 stays 0 = unknown)."""
    return np.asarray(depth_mm).astype(np.float32) * np.float32(DEPTH_UNIT_M)


def depth_to_mm16(depth_m: np.ndarray) -> np.ndarray:
    """float metres (0 / NaN / inf unknown) -> uint16 millimetres, 0 where unknown or out of range."""
    d = np.asarray(depth_m, dtype=np.float64)
    mm = np.rint(np.where(np.isfinite(d), d, 0.0) / DEPTH_UNIT_M)
    mm[(mm <= 0) | (mm > DEPTH_PNG_MAX_MM)] = 0
    return mm.astype(np.uint16)
