"""The options of :func:`~sldv_core.sim.rig_from_geometry`: how the simulated rig stands around a structure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import validation as v
from ..exceptions import InputError

__all__ = ["RigOptions"]


@dataclass(frozen=True)
class RigOptions:
    """How :func:`rig_from_geometry` sets the simulated rig up around a structure.

    Values are checked when the object is made, and it is frozen: change one
    with :func:`dataclasses.replace`.

    Parameters
    ----------
    amplitude_mm_s : float
        Peak velocity of an FE mode shape, mm/s (> 0; not used with ``ods``).
    n_heads : int
        Heads placed around the structure (>= 3 for 3D fusion).
    n_targets : int
        Registration targets: well-spread surface nodes that every head sees (>= 4).
    cone_deg : float
        Half-angle of the cone around ``axis`` the heads stand on, degrees, in ``[0, 90)``.
    axis : array_like, shape (3,), optional
        Axis of that cone, from the structure toward the heads (default :func:`view_axis`).
    distance_mm : float, optional
        Distance of the heads from the structure's centre, mm (default 3 x the
        bounding-box diagonal, at least 300 mm).
    input_sigma : float
        Registration input noise, in the scanner's input unit (V).
    ldv_sigma_mm_s : float
        LDV noise, mm/s (each of the real and imaginary parts).

    Raises
    ------
    InputError
        A value of the wrong type or out of its range, named as ``RigOptions.<field>``.

    Examples
    --------
    >>> RigOptions(n_heads=4, cone_deg=30).n_heads
    4
    >>> RigOptions(n_targets=3)
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: RigOptions.n_targets must be an integer >= 4 (for pose estimation); got 3
    """

    amplitude_mm_s: float = 100.0
    n_heads: int = 3
    n_targets: int = 8
    cone_deg: float = 40.0
    axis: tuple[float, float, float] | None = None
    distance_mm: float | None = None
    input_sigma: float = 2e-3
    ldv_sigma_mm_s: float = 0.2

    def __post_init__(self) -> None:
        for name, least, why in (("n_heads", 3, "for 3D fusion"), ("n_targets", 4, "for pose estimation")):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < least:
                raise InputError(f"RigOptions.{name} must be an integer >= {least} ({why}); got {value!r}")
            object.__setattr__(self, name, int(value))
        cone = v.non_negative(self.cone_deg, "RigOptions.cone_deg")
        if cone >= 90:
            raise InputError(f"RigOptions.cone_deg must be below 90; got {cone:g}")
        checked = {
            "amplitude_mm_s": v.positive(self.amplitude_mm_s, "RigOptions.amplitude_mm_s"),
            "cone_deg": cone,
            "input_sigma": v.non_negative(self.input_sigma, "RigOptions.input_sigma"),
            "ldv_sigma_mm_s": v.non_negative(self.ldv_sigma_mm_s, "RigOptions.ldv_sigma_mm_s"),
        }
        if self.distance_mm is not None:
            checked["distance_mm"] = v.positive(self.distance_mm, "RigOptions.distance_mm")
        if self.axis is not None:
            ax = v.as_array(self.axis, "RigOptions.axis")
            if ax.shape != (3,) or np.linalg.norm(ax) == 0:
                raise InputError(f"RigOptions.axis must be a non-zero 3-vector; got {np.asarray(self.axis).tolist()}")
            checked["axis"] = tuple(float(c) for c in ax)
        for name, value in checked.items():
            object.__setattr__(self, name, value)
