"""Opening campaign files for the campaign commands (one place for the read-only/writable choice)."""

from __future__ import annotations

from pathlib import Path

from ..exceptions import FileFormatError

__all__ = ["open_campaign"]


def open_campaign(path, *, readonly: bool = False):
    """``Campaign.open(path)``: missing files, directories and foreign files give a one-line FileFormatError."""
    from ..campaign import Campaign

    p = Path(path)
    if not p.exists():
        raise FileFormatError(f"{p}: no such campaign file (create one with `sldv campaign new`)")
    try:
        return Campaign.open(p, readonly=readonly)
    except TypeError:  # a Campaign without read-only opening
        return Campaign.open(p)
