"""Pixel helpers of the PyVista plugin tests (imported by path: the tests run in importlib mode)."""

from __future__ import annotations

import numpy as np


def project(plotter, xyz) -> np.ndarray:
    """World points (mm) to image pixels (column, row from the top) of the plotter's main renderer."""
    from vtkmodules.vtkRenderingCore import vtkCoordinate

    coord = vtkCoordinate()
    coord.SetCoordinateSystemToWorld()
    h = plotter.window_size[1]
    out = []
    for p in np.atleast_2d(np.asarray(xyz, float)):
        coord.SetValue(*p)
        x, y = coord.GetComputedDoubleDisplayValue(plotter.renderer)
        out.append((x, h - 1 - y))
    return np.array(out)


def rgb(plotter) -> np.ndarray:
    """The plotter's picture as an int (h, w, 3) array."""
    return np.asarray(plotter.screenshot(return_img=True))[:, :, :3].astype(int)


def coloured(img, threshold: int = 50) -> np.ndarray:
    """Mask of saturated pixels (not grey, black or white)."""
    return (img.max(axis=-1) - img.min(axis=-1)) > threshold


def redrawn(plotter) -> np.ndarray:
    """Draw the scene now and read the picture back (pyvista's ``screenshot`` alone returns the last frame)."""
    rgb(plotter)  # the first frame, if the plotter has not drawn one (``render()`` does nothing before it)
    plotter.render()
    return rgb(plotter)
