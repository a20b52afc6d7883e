"""Errors and warnings raised by :mod:`sldv_core`.

Every error is rooted at :class:`SLDVError` and also subclasses the matching
built-in exception, so ``except ValueError`` keeps working for callers that do
not know this package.
"""

from __future__ import annotations

__all__ = [
    "SLDVError",
    "InputError",
    "TooFewTargetsError",
    "NonFiniteError",
    "ShapeMismatchError",
    "DuplicateTargetsError",
    "DegenerateGeometryError",
    "InputOutOfRangeError",
    "MissingRangesError",
    "ConvergenceError",
    "FileFormatError",
    "ControllerError",
    "ControllerConnectionError",
    "ControllerTimeout",
    "SLDVWarning",
    "CalibrationWarning",
]


class SLDVError(Exception):
    """Root of every error raised by sldv."""


class InputError(SLDVError, ValueError):
    """An argument is malformed or physically meaningless."""


class TooFewTargetsError(InputError):
    """Fewer registration targets than the method needs."""


class NonFiniteError(InputError):
    """An input holds NaN or infinity."""


class ShapeMismatchError(InputError):
    """Arrays that must describe the same targets have different lengths or shapes."""


class DuplicateTargetsError(InputError):
    """Two registration targets share coordinates or inputs."""


class DegenerateGeometryError(InputError):
    """Targets are collinear (or coincident): the pose is not determined."""


class InputOutOfRangeError(InputError):
    """Scanner inputs lie outside the scanner's limits."""


class MissingRangesError(InputError):
    """A reference method was called without the range guesses it needs."""


class ConvergenceError(SLDVError, RuntimeError):
    """An iterative estimator did not converge."""


class FileFormatError(SLDVError, ValueError):
    """A file is damaged, truncated, of an unknown version, or not of the expected kind."""


class ControllerError(SLDVError):
    """Base of the errors that come from the scanner/LDV controller link."""


class ControllerConnectionError(ControllerError, ConnectionError):
    """The controller cannot be reached or the link dropped."""


class ControllerTimeout(ControllerError, TimeoutError):
    """The controller did not answer, settle or update in time."""


class SLDVWarning(UserWarning):
    """Base of the warnings issued by sldv."""


class CalibrationWarning(SLDVWarning):
    """The data cannot determine a requested calibration parameter well."""
