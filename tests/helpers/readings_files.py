"""Readings files as other instruments write them, for the import tests: a CSV of complex spectra."""

from __future__ import annotations

from pathlib import Path

__all__ = ["spectra_csv"]


def spectra_csv(path, ids, freqs, values, beams, cols) -> Path:
    """Write ``point_id,frequency_hz,re,im`` + ``cols`` (vx,vy or ex,ey,ez) rows, floats exactly (repr)."""
    rows = ["point_id,frequency_hz,re,im," + ",".join(cols)]
    for pid, vals, b in zip(ids, values, beams):
        for f, val in zip(freqs, vals):
            rows.append(
                f"{pid},{float(f)!r},{float(val.real)!r},{float(val.imag)!r}," + ",".join(repr(float(x)) for x in b)
            )
    path = Path(path)
    path.write_text("\n".join(rows) + "\n")
    return path
