"""Input checks shared by sldv_core and its plugins: the public face of :mod:`sldv_core._validation`.

Each helper turns a user's argument into a clean array or number, or raises an
:class:`~sldv_core.exceptions.SLDVError` subclass whose message names the
argument: :class:`~sldv_core.exceptions.NonFiniteError`,
:class:`~sldv_core.exceptions.ShapeMismatchError`,
:class:`~sldv_core.exceptions.InputError`, and
:class:`~sldv_core.exceptions.FileFormatError` for files. Plugins use these, so
their errors read like the core's.

Examples
--------
>>> from sldv_core.validation import as_points, positive
>>> as_points([1, 2, 3]).shape
(1, 3)
>>> positive(-1, "radius_mm")
Traceback (most recent call last):
...
sldv_core.exceptions.InputError: radius_mm must be positive and finite; got -1
"""

from __future__ import annotations

from ._validation import (
    MIN_TARGETS,
    as_array,
    as_inputs,
    as_points,
    check_names,
    check_targets,
    choice,
    input_sigma,
    non_negative,
    output_file,
    output_folder,
    per_target,
    positive,
    read_text,
    repeated_column,
    same_length,
)

__all__ = [
    "MIN_TARGETS",
    "as_array",
    "as_inputs",
    "as_points",
    "check_names",
    "check_targets",
    "choice",
    "input_sigma",
    "non_negative",
    "output_file",
    "output_folder",
    "per_target",
    "positive",
    "read_text",
    "repeated_column",
    "same_length",
]
