"""Aiming the beam: scanner inputs, visibility and incidence of points, scan order and scan lists.

The modules inside are private; these are the public names (``sldv_core.aiming.X``,
also re-exported by :mod:`sldv_core`).
"""

from ._aim import AimResult, aim, default_tolerance_mm, path_length, scan_order, visible_from
from ._scan_list import ScanList, make_scan_list, read_scan_list

__all__ = [
    "AimResult",
    "aim",
    "visible_from",
    "default_tolerance_mm",
    "scan_order",
    "path_length",
    "ScanList",
    "make_scan_list",
    "read_scan_list",
]
