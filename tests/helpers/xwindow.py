"""Real windows under our own Xvfb, driven with xdotool: shared by the PyVista plugin's window tests.

``tests/sldv_pyvista/conftest.py`` makes :func:`start_display` the ``display`` fixture.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator

import pytest

__all__ = ["require_tools", "start_display", "xdotool"]


def require_tools() -> None:
    """Skip (a failure under ./dev/test) unless Xvfb and xdotool are installed."""
    missing = [t for t in ("Xvfb", "xdotool") if shutil.which(t) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} required (Debian packages xvfb, xdotool); ./dev/test installs them as root")


def start_display() -> Iterator[str]:
    """Our own Xvfb on a display number it picks itself (-displayfd): no clash with other test runs."""
    require_tools()
    r, w = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(w), "-screen", "0", "1280x1024x24", "-nolisten", "tcp"],
        pass_fds=(w,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(w)
    with os.fdopen(r) as fh:
        number = fh.readline().strip()
    if not number:
        proc.kill()
        pytest.fail("Xvfb did not start")
    try:
        yield f":{number}"
    finally:
        proc.kill()
        proc.wait(10)


def xdotool(disp: str, *args, timeout: float = 60) -> subprocess.CompletedProcess:
    """Run xdotool on display ``disp``; the completed process (its stdout holds what it found)."""
    return subprocess.run(
        ["xdotool", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ, DISPLAY=disp),
    )
