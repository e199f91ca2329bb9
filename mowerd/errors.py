"""The package's exception hierarchy.

Every error a user can cause (a bad file, a bad port, a bad config key) is a
``MowerdError`` whose message is one line naming the file, field or port; the
CLI prints that line and exits with status 2.  Recoverable run-time faults
(a lost camera, an unplugged cable) have their own subclasses so the daemon
can tell them apart from programming errors.
"""

from __future__ import annotations


class MowerdError(Exception):
    """Base class of every error raised on purpose by mowerd."""


class ConfigError(MowerdError):
    """An invalid configuration value, key or file."""


class DisparityRangeError(ConfigError):
    """A calibration and ``depth.min_range_m`` that ask for a disparity search wider than the image."""


class RecordingError(MowerdError):
    """A recording folder that cannot be read or written (names the file and field)."""


class CalibrationError(RecordingError):
    """A missing or invalid calibration."""


class CameraError(MowerdError):
    """A frame source that cannot deliver frames."""


class CameraLostError(CameraError):
    """The camera went away; the caller may retry later."""


class LinkError(MowerdError):
    """The link to the motor controller cannot be opened or used."""


class LinkLostError(LinkError):
    """The link went away (cable unplugged, device vanished); reopen later."""


class ModelError(MowerdError):
    """A detector model that cannot be loaded or has the wrong outputs."""
