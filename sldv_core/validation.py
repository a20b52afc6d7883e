"""Input checks, done once at the public entry points, shared by sldv_core and its plugins.

Each helper turns a user's argument into a clean array or number, or raises an
:class:`~sldv_core.exceptions.SLDVError` subclass whose message names the
argument (and, where it helps, the offending target):
:class:`~sldv_core.exceptions.NonFiniteError`,
:class:`~sldv_core.exceptions.ShapeMismatchError`,
:class:`~sldv_core.exceptions.InputError`, and
:class:`~sldv_core.exceptions.FileFormatError` for files. Everything below a
public function may assume its arrays are finite, float64 and of the right
shape. Plugins use these too, so their errors read like the core's.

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

import errno
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from .exceptions import (
    DegenerateGeometryError,
    DuplicateTargetsError,
    FileFormatError,
    InputError,
    NonFiniteError,
    ShapeMismatchError,
    TooFewTargetsError,
)

__all__ = [
    "ID_PATTERN",
    "check_id",
    "MIN_TARGETS",
    "MAX_EXTENT_MM",
    "read_text",
    "repeated_column",
    "output_file",
    "output_folder",
    "as_array",
    "as_points",
    "as_inputs",
    "same_length",
    "check_names",
    "check_targets",
    "input_sigma",
    "per_target",
    "positive",
    "non_negative",
    "seed",
    "choice",
    "line_index",
    "finite",
]

MIN_TARGETS = 4
# Targets farther than this (mm) from the others are a typo or a unit mix-up, not a test rig.
MAX_EXTENT_MM = 1e8


_DENSE_MAX = 128  # up to this many targets, an n x n check (at most 400 kB)


def _first_close_pair(a: np.ndarray, tol: float, p: float) -> tuple[int, int] | None:
    """The first (i, j), i < j, in row order with ``|a_i - a_j|_p <= tol``, or None; O(n log n), O(n) memory."""
    if len(a) < 2:
        return None
    if len(a) <= _DENSE_MAX:
        # a few targets (the usual case): the dense pairwise check is faster than building a tree
        d = np.abs(a[:, None, :] - a[None, :, :])
        d = d.max(axis=-1) if p == np.inf else np.sqrt((d**2).sum(axis=-1))
        i, j = np.nonzero(np.triu(d <= tol, 1))
        return (int(i[0]), int(j[0])) if i.size else None
    tree = cKDTree(a)
    d, k = tree.query(a, k=2, p=p)
    # the self-match is one of the two nearest; a point with a twin has a neighbour other than itself within tol
    other = np.where(k[:, 0] == np.arange(len(a)), d[:, 1], d[:, 0])
    close = np.flatnonzero(other <= tol)
    if close.size == 0:
        return None
    i = int(close[0])
    j = min(int(m) for m in tree.query_ball_point(a[i], tol, p=p) if m != i)
    return (i, j) if i < j else (j, i)


def read_text(path: str | os.PathLike, what: str, *, encoding: str = "utf-8") -> str:
    """The text of the file ``what`` (e.g. "targets file") at ``path``, or a :class:`FileFormatError` saying why not.

    Every reason a file cannot be read (missing, a folder, no permission, not
    text) is one message naming the path, so that no caller leaks an ``OSError``.

    Examples
    --------
    >>> import tempfile
    >>> read_text(tempfile.gettempdir(), "targets file")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.FileFormatError: ...: is a folder, not a targets file
    """
    p = Path(path)
    try:
        return p.read_text(encoding=encoding)
    except FileNotFoundError:
        raise FileFormatError(f"{p}: no such {what}") from None
    except IsADirectoryError:
        raise FileFormatError(f"{p}: is a folder, not a {what}") from None
    except PermissionError:
        raise FileFormatError(f"{p}: cannot read the {what}: permission denied") from None
    except UnicodeDecodeError:
        raise FileFormatError(f"{p}: not a text file (expected a {what})") from None
    except OSError as exc:
        if exc.errno == errno.ENOTDIR:
            raise FileFormatError(f"{p}: no such {what} (a part of the path is not a folder)") from None
        raise FileFormatError(f"{p}: cannot read the {what}: {exc.strerror or exc}") from None


def _label(names: Sequence[str] | None, i: int) -> str:
    return f"target {names[i]!r}" if names is not None else f"row {i}"


def repeated_column(header: Sequence[str]) -> str | None:
    """The first column name that appears twice in a CSV header (compared as given), or None.

    Examples
    --------
    >>> repeated_column(["name", "x", "y", "x"])
    'x'
    """
    seen = set()
    for c in header:
        if c in seen:
            return c
        seen.add(c)
    return None


def output_file(path: str | os.PathLike, what: str, *, atomic: bool = True) -> Path:
    """``path`` as a file that can be written, or an :class:`InputError` saying why not (checked before any work).

    ``atomic``: the file is written whole beside itself and renamed (:func:`sldv_core.atomic_file`),
    so its folder must be writable even when the file exists; otherwise (a file appended in
    place) a writable existing file is enough.

    Examples
    --------
    >>> import tempfile
    >>> output_file(tempfile.gettempdir(), "UFF file")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: ...: is a folder; give the UFF file's name
    """
    p = Path(path)
    if p.is_dir():
        raise InputError(f"{p}: is a folder; give the {what}'s name")
    parent = p.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{p}: cannot write the {what}: {parent} is not a folder")
    folder_ok = os.access(parent, os.W_OK | os.X_OK)
    if not folder_ok and (atomic or not p.parent.exists() or not p.exists()):
        raise InputError(f"{p}: cannot write the {what}: this user may not create files in {os.path.abspath(parent)}")
    if p.exists() and not os.access(p, os.W_OK) and not folder_ok:
        raise InputError(f"{p}: cannot write the {what}: permission denied")
    return p


def output_folder(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Create the folder ``path`` (and its parents) or raise an :class:`InputError` saying why it cannot be.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "a-file"
    >>> _ = f.write_text("x")
    >>> output_folder(f)  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: ...a-file: cannot be the output folder: it is an existing file
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{p}: cannot be the {what}: it is an existing file")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise InputError(f"{p}: cannot create the {what}: a part of the path is an existing file") from None
    except NotADirectoryError:
        raise InputError(f"{p}: cannot create the {what}: a part of the path is not a folder") from None
    except PermissionError:
        raise InputError(f"{p}: cannot create the {what}: permission denied") from None
    except OSError as exc:
        raise InputError(f"{p}: cannot create the {what}: {exc.strerror or exc}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise InputError(f"{p}: cannot write into the {what}: permission denied")
    return p


def as_array(value: ArrayLike, name: str, *, shape_tail: tuple[int, ...] = (), ndim: int | None = None) -> np.ndarray:
    """Convert to a finite float64 array with the given trailing shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric: {exc}") from None
    if ndim is not None and arr.ndim != ndim:
        tail = "".join(f", {n}" for n in shape_tail)
        raise ShapeMismatchError(f"{name} must have shape (n{tail}); got an array of shape {arr.shape}")
    if shape_tail and arr.shape[arr.ndim - len(shape_tail) :] != shape_tail:
        tail = "".join(f", {n}" for n in shape_tail)
        raise ShapeMismatchError(f"{name} must have shape (n{tail}); got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        where = np.argwhere(bad)[0]
        raise NonFiniteError(f"{name} contains NaN or infinity (first at index {tuple(int(i) for i in where)})")
    return arr


def as_points(value: ArrayLike, name: str = "points") -> np.ndarray:
    """(n, 3) finite array of coordinates."""
    arr = as_array(value, name)
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ShapeMismatchError(f"{name} must have shape (n, 3); got {arr.shape}")
    return arr


def as_inputs(value: ArrayLike, name: str = "inputs") -> np.ndarray:
    """(n, 2) finite array of scanner inputs."""
    arr = as_array(value, name)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeMismatchError(f"{name} must have shape (n, 2); got {arr.shape}")
    return arr


def same_length(**arrays: np.ndarray) -> int:
    """The common length of the arrays (one row per target), or :class:`ShapeMismatchError` naming each length."""
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k}: {n}" for k, n in lengths.items())
        raise ShapeMismatchError(f"arguments describe different numbers of targets ({desc})")
    return next(iter(lengths.values()))


def check_names(names: Sequence[object] | None, n: int) -> list[str]:
    """``n`` unique target names as strings (``"0"``, ``"1"``... when None)."""
    if names is None:
        return [str(i) for i in range(n)]
    names = [str(s) for s in names]
    if len(names) != n:
        raise ShapeMismatchError(f"names has {len(names)} entries for {n} targets")
    if len(set(names)) != n:
        dup = sorted({s for s in names if names.count(s) > 1})
        raise DuplicateTargetsError(f"target names are not unique: {', '.join(dup)}")
    return names


def check_targets(
    points: np.ndarray,
    inputs: np.ndarray,
    names: Sequence[str] | None,
    *,
    min_targets: int = MIN_TARGETS,
) -> None:
    """Reject too few, duplicate or collinear registration targets."""
    n = same_length(points=points, inputs=inputs)
    if n < min_targets:
        raise TooFewTargetsError(f"pose estimation needs at least {min_targets} registration targets; got {n}")
    # Duplicates by nearest neighbour in a KD-tree: O(n log n) time and O(n) memory (an n x n
    # distance matrix of 10 000 targets took 6.3 GB). The tolerance scales with the typical
    # spread of the targets (median distance to their median), so that one far-off target
    # does not make every other pair "the same".
    centre = np.median(points, axis=0)
    spread = float(np.median(np.linalg.norm(points - centre, axis=1)))
    scale = max(spread, float(np.abs(centre).max()), 1.0)
    pair = _first_close_pair(points, 1e-9 * scale, 2)
    if pair is not None:
        i, j = pair
        raise DuplicateTargetsError(
            f"{_label(names, i)} and {_label(names, j)} have the same coordinates {points[i].tolist()}"
        )
    in_scale = max(float(np.abs(inputs).max()), 1.0)
    pair = _first_close_pair(inputs, 1e-12 * in_scale, np.inf)
    if pair is not None:
        i, j = pair
        raise DuplicateTargetsError(
            f"{_label(names, i)} and {_label(names, j)} have the same scanner inputs {inputs[i].tolist()}"
            " but different coordinates"
        )
    far = np.linalg.norm(points - centre, axis=1) > MAX_EXTENT_MM
    if far.any():
        i = int(np.argmax(far))
        raise InputError(
            f"{_label(names, i)}: coordinates {points[i].tolist()} mm are more than {MAX_EXTENT_MM / 1e6:g} km from "
            "the other targets; check the units and the row"
        )
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] <= 1e-6 * sv[0]:
        raise DegenerateGeometryError(
            f"the {n} registration targets are collinear (singular values {sv.round(6).tolist()} mm): "
            "the rotation about their line is not determined; add a target off that line"
        )


def input_sigma(value: float | ArrayLike | None) -> np.ndarray:
    """The input noise standard deviation per axis, shape (2,), from None (ones), a number or two numbers.

    Examples
    --------
    >>> input_sigma(0.01).tolist()
    [0.01, 0.01]
    >>> input_sigma([1, 2, 3])
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.ShapeMismatchError: input_sigma must be one number or one per axis (X, Y); got shape (3,)
    """
    if value is None:
        return np.ones(2)
    s = as_array(value, "input_sigma")
    if s.shape not in ((), (1,), (2,)):
        raise ShapeMismatchError(f"input_sigma must be one number or one per axis (X, Y); got shape {s.shape}")
    s = np.broadcast_to(s.reshape(-1), (2,)).astype(float)
    if np.any(s <= 0):
        raise InputError(f"input_sigma must be positive; got {value!r}")
    return s


def per_target(value: float | ArrayLike, name: str, n: int) -> np.ndarray:
    """One number per target, shape (n,), from a number or an (n,) array (ShapeMismatchError otherwise)."""
    a = as_array(value, name)
    if a.shape not in ((), (1,), (n,)):
        raise ShapeMismatchError(f"{name} must be one number or one per target ({n}); got shape {a.shape}")
    return np.broadcast_to(a.reshape(-1), (n,)).astype(float)


def positive(value: object, name: str) -> float:
    """``value`` as a finite float > 0, or :class:`InputError` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be positive and finite; got {value!r}")
    return v


def non_negative(value: object, name: str) -> float:
    """``value`` as a finite float >= 0, or :class:`InputError` naming ``name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(v) or v < 0:
        raise InputError(f"{name} must be non-negative and finite; got {value!r}")
    return v


def seed(value: object, name: str = "seed") -> int:
    """``value`` as a non-negative int seed for ``numpy.random.default_rng``, or :class:`InputError`.

    >>> seed(3)
    3
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be a non-negative integer; got {value!r}")
    if value < 0:  # int() so that numpy 1.x and 2.x word it alike
        raise InputError(f"{name} must be a non-negative integer; got {int(value)!r}")
    return int(value)


def line_index(value: object, n_lines: int, name: str = "line", *, what: str = "the fusion result") -> int:
    """``value`` as the index of one of ``n_lines`` frequency lines, ``0 <= k < n_lines``, or :class:`InputError`.

    A negative index is refused rather than counted from the end: ``line=-1`` is a slip, not a request
    for the last line. A whole float (``2.0``, from a slider) is taken; ``2.5``, NaN and True are not.

    Examples
    --------
    >>> line_index(2, 3), line_index(2.0, 3)
    (2, 2)
    >>> line_index(-1, 3)
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: line -1 does not exist: the fusion result has 3 lines
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer, float, np.floating)):
        raise InputError(f"{name} must be an integer; got {value!r}")
    if isinstance(value, (float, np.floating)):
        if not (np.isfinite(value) and float(value).is_integer()):
            raise InputError(f"{name} must be an integer; got {float(value)!r}")
        value = int(value)
    k = int(value)
    if not 0 <= k < n_lines:
        raise InputError(f"{name} {k} does not exist: {what} has {n_lines} lines")
    return k


def finite(value: object, name: str) -> float:
    """``value`` as a finite float, or :class:`InputError` naming ``name`` (a phase of NaN draws nothing).

    Examples
    --------
    >>> finite(90, "phase_deg")
    90.0
    >>> finite(float("nan"), "phase_deg")
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: phase_deg must be a finite number; got nan
    """
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(v):
        raise InputError(f"{name} must be a finite number; got {v!r}")
    return v


def choice(value: object, name: str, options: Sequence[str]) -> str:
    """``value`` if it is one of ``options``, else :class:`InputError` listing them."""
    if value not in options:
        raise InputError(f"unknown {name} {value!r}; choose one of {', '.join(options)}")
    return value


#: The ids sldv gives and accepts for placements (and that ``--placements P1,P2`` can name): a letter
#: or digit, then letters, digits, ``_``, ``.`` or ``-``, at most 64 characters.
ID_PATTERN = r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}"


def check_id(value: object, what: str = "placement id") -> str:
    """``value`` as an id that follows :data:`ID_PATTERN`, or an InputError that shows it.

    Examples
    --------
    >>> check_id("P1")
    'P1'
    >>> check_id("A,B")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: placement id 'A,B' is not valid: use letters, digits, '_', '.' or '-' ...
    """
    text = value if isinstance(value, str) else None
    if text is None or re.fullmatch(ID_PATTERN, text) is None:
        raise InputError(
            f"{what} {value!r} is not valid: use letters, digits, '_', '.' or '-' (starting with a letter or "
            "digit, at most 64)"
        )
    return text
