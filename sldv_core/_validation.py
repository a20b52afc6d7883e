"""Input checks done once, at the public entry points.

Everything below a public function may assume its arrays are finite, float64
and of the right shape; errors raised here name the argument and, where it
helps, the offending target.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .exceptions import (
    DegenerateGeometryError,
    DuplicateTargetsError,
    InputError,
    NonFiniteError,
    ShapeMismatchError,
    TooFewTargetsError,
)

MIN_TARGETS = 4


def _label(names: Sequence[str] | None, i: int) -> str:
    return f"target {names[i]!r}" if names is not None else f"row {i}"


def as_array(value, name: str, *, shape_tail: tuple[int, ...] = (), ndim: int | None = None) -> np.ndarray:
    """Convert to a finite float64 array with the given trailing shape."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be numeric: {exc}") from None
    if ndim is not None and arr.ndim != ndim:
        tail = "".join(f", {n}" for n in shape_tail)
        raise ShapeMismatchError(
            f"{name} must have shape (n{tail}); got an array of shape {arr.shape}"
        )
    if shape_tail and arr.shape[arr.ndim - len(shape_tail):] != shape_tail:
        tail = "".join(f", {n}" for n in shape_tail)
        raise ShapeMismatchError(f"{name} must have shape (n{tail}); got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        where = np.argwhere(bad)[0]
        raise NonFiniteError(
            f"{name} contains NaN or infinity (first at index {tuple(int(i) for i in where)})"
        )
    return arr


def as_points(value, name: str = "points") -> np.ndarray:
    """(n, 3) finite array of coordinates."""
    arr = as_array(value, name)
    if arr.ndim == 1 and arr.shape == (3,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ShapeMismatchError(f"{name} must have shape (n, 3); got {arr.shape}")
    return arr


def as_inputs(value, name: str = "inputs") -> np.ndarray:
    """(n, 2) finite array of scanner inputs."""
    arr = as_array(value, name)
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeMismatchError(f"{name} must have shape (n, 2); got {arr.shape}")
    return arr


def same_length(**arrays: np.ndarray) -> int:
    lengths = {k: len(v) for k, v in arrays.items()}
    if len(set(lengths.values())) > 1:
        desc = ", ".join(f"{k}: {n}" for k, n in lengths.items())
        raise ShapeMismatchError(f"arguments describe different numbers of targets ({desc})")
    return next(iter(lengths.values()))


def check_names(names, n: int) -> list[str]:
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
        raise TooFewTargetsError(
            f"pose estimation needs at least {min_targets} registration targets; got {n}"
        )
    scale = max(float(np.ptp(points, axis=0).max()), 1e-300)
    dp = np.linalg.norm(points[:, None, :] - points[None, :, :], axis=-1)
    iu = np.triu_indices(n, 1)
    close = dp[iu] <= 1e-9 * scale
    if close.any():
        k = int(np.argmax(close))
        i, j = int(iu[0][k]), int(iu[1][k])
        raise DuplicateTargetsError(
            f"{_label(names, i)} and {_label(names, j)} have the same coordinates {points[i].tolist()}"
        )
    in_scale = max(float(np.abs(inputs).max()), 1.0)
    di = np.abs(inputs[:, None, :] - inputs[None, :, :]).max(axis=-1)
    close = di[iu] <= 1e-12 * in_scale
    if close.any():
        k = int(np.argmax(close))
        i, j = int(iu[0][k]), int(iu[1][k])
        raise DuplicateTargetsError(
            f"{_label(names, i)} and {_label(names, j)} have the same scanner inputs {inputs[i].tolist()}"
            " but different coordinates"
        )
    centred = points - points.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    if sv[1] <= 1e-6 * sv[0]:
        raise DegenerateGeometryError(
            f"the {n} registration targets are collinear (singular values {sv.round(6).tolist()} mm): "
            "the rotation about their line is not determined; add a target off that line"
        )


def positive(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(v) or v <= 0:
        raise InputError(f"{name} must be positive and finite; got {value!r}")
    return v


def non_negative(value, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number; got {value!r}") from None
    if not np.isfinite(v) or v < 0:
        raise InputError(f"{name} must be non-negative and finite; got {value!r}")
    return v


def choice(value, name: str, options: Sequence[str]) -> str:
    if value not in options:
        raise InputError(f"unknown {name} {value!r}; choose one of {', '.join(options)}")
    return value
