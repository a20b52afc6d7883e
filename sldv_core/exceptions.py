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
    "ImplausiblePoseError",
    "RegisterMapError",
    "DuplicateMeasurementError",
    "CampaignWriteError",
    "ReadOnlyCampaignError",
    "CampaignLockedError",
    "MissingDependencyError",
    "ControllerError",
    "ControllerConnectionError",
    "ControllerTimeout",
    "ModbusExceptionError",
    "MeasurementError",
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


class RegisterMapError(FileFormatError):
    """A Modbus register map is malformed: the message names the entry at fault."""


class DuplicateMeasurementError(InputError):
    """A measurement of this (placement, point) is already in the campaign."""


class ImplausiblePoseError(InputError):
    """A pose fit that the data do not support (refused unless forced).

    Parameters
    ----------
    message : str
        The one-line error, naming the placement and the check that failed.
    result : PoseResult, optional
        The refused fit, for a caller that wants to inspect or force it.
    """

    def __init__(self, message: str, *, result: object | None = None):
        super().__init__(message)
        self.result = result


class CampaignWriteError(SLDVError, OSError):
    """A campaign file cannot be written (read-only, locked by another writer, disk full...)."""


class ReadOnlyCampaignError(CampaignWriteError, PermissionError):
    """The campaign is open read-only, or the user may not write its file (or roll back its journal)."""


class CampaignLockedError(CampaignWriteError):
    """Another process held the campaign file's write lock for longer than the wait allows."""


class MissingDependencyError(SLDVError, ImportError):
    """An optional package (VTK, pyuff, pymodbus, pyvista) is needed for this and is not installed."""


class ControllerError(SLDVError):
    """Base of the errors that come from the scanner/LDV controller link."""


class ControllerConnectionError(ControllerError, ConnectionError):
    """The controller cannot be reached or the link dropped."""


class ControllerTimeout(ControllerError, TimeoutError):
    """The controller did not answer, settle or update in time."""


class ModbusExceptionError(ControllerError):
    """The controller answered a request with a Modbus exception response.

    Parameters
    ----------
    message : str
        The one-line error.
    code : int
        Modbus exception code (1 illegal function, 2 illegal address, ...).
    function_code : int
        Function code of the failed request.
    table : str
        Register table of the request (``"holding"``, ``"input"``, ...).
    address : int
        First address of the failed request (0-based).
    count : int
        Number of registers requested.

    Attributes
    ----------
    code, function_code, table, address, count
        As given.
    """

    def __init__(self, message: str, *, code: int, function_code: int, table: str, address: int, count: int):
        super().__init__(message)
        self.code = code
        self.function_code = function_code
        self.table = table
        self.address = address
        self.count = count


class MeasurementError(ControllerError):
    """The controller returned a measurement that cannot be used (NaN, out of range, signal lost)."""


class SLDVWarning(UserWarning):
    """Base of the warnings issued by sldv."""


class CalibrationWarning(SLDVWarning):
    """The data cannot determine a requested calibration parameter well."""
