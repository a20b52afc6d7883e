"""Shared pieces of the PyVista plugin tests: a small fused campaign, projection of world points to pixels."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from xwindow import start_display

pv = pytest.importorskip("pyvista")

if not os.environ.get("DISPLAY"):
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
pv.OFF_SCREEN = True


@pytest.fixture()
def display():
    """Our own Xvfb (``tests/helpers/xwindow.py``), for the tests of real windows."""
    yield from start_display()


@pytest.fixture(scope="session")
def demo_campaign_path(tmp_path_factory) -> Path:
    """The demo's campaign (40 points), made once per session with the library."""
    from sldv_core.demo import run_demo

    out = tmp_path_factory.mktemp("demo-campaign")
    run_demo(out, n_points=40, picture=False)
    return out / "campaign.sldv"
