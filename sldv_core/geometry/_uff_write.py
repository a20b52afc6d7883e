"""Export to Universal File Format: nodes (dataset 15), fused ODS (55), measured spectra (58).

Uses ``pyuff`` (``pip install pyuff``), imported only when exporting, so
``sldv_core`` itself does not need it. Units are those of the campaign: mm for
coordinates, mm/s for velocities, Hz; UFF node labels are the point ids when
they are all positive integers, else 1, 2, ... in the campaign's point order
(see :func:`node_numbers`). Dataset 55 is written by pyuff with 6 significant
digits; dataset 58 (ASCII, double precision) with 12.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .. import validation as v
from ..atomic import atomic_file, remove_quietly
from ..exceptions import InputError, ShapeMismatchError
from ..optional import import_optional

__all__ = ["export_uff", "node_numbers", "import_pyuff"]


def import_pyuff():
    """The pyuff module, or a MissingDependencyError saying how to install it."""
    return import_optional("pyuff", purpose="UFF export", extra="uff")


def node_numbers(point_ids: ArrayLike) -> np.ndarray:
    """Give the UFF node labels of point ids.

    The ids themselves when all are distinct positive integers (written without sign or leading
    zeros), else 1..n in the given order.

    Parameters
    ----------
    point_ids : array_like of str or int, shape (n,)
        The campaign's point ids.

    Returns
    -------
    ndarray of int64, shape (n,)
        The node label of each point.

    Examples
    --------
    >>> node_numbers(["3", "1", "7"]).tolist(), node_numbers(["a", "b"]).tolist()
    ([3, 1, 7], [1, 2])
    """
    ids = [str(p) for p in point_ids]
    try:
        nums = np.array([int(p) for p in ids], dtype=np.int64)
        if len(set(nums.tolist())) == len(ids) and (nums > 0).all() and all(str(n) == p for n, p in zip(nums, ids)):
            return nums
    except ValueError:
        pass
    return np.arange(1, len(ids) + 1, dtype=np.int64)


def _abscissa(freq: np.ndarray, what: str):
    """(x padded to >= 2 values, even) for pyuff, which takes the spacing from x[1] - x[0]."""
    if len(freq) == 1:
        return np.array([freq[0], freq[0] + 1.0]), 1
    step = np.diff(freq)
    if np.allclose(step, step[0], rtol=1e-9, atol=0):
        return freq, 1
    return freq, 0


def export_uff(
    path: str | os.PathLike,
    campaign: Any,
    *,
    ods: ArrayLike | None = None,
    ods_frequency_hz: float | ArrayLike | None = None,
    spectra: bool = True,
    progress: Callable[[int, int], object] | None = None,
    ods_note: str = "",
) -> dict:
    """Write the campaign's nodes, a fused ODS and the measurements to one UFF file (atomically).

    Parameters
    ----------
    path : str or PathLike
        The UFF file to write (replaced whole, or not at all).
    campaign : Campaign
        Gives the nodes (its measurement points, dataset 15) and, with
        ``spectra``, one dataset 58 per measurement.
    ods : array_like, shape (n_points, 3) or (n_points, 3, n_lines), optional
        Fused complex velocity (mm/s, structure frame) at every campaign point,
        in the campaign's point order; NaN rows (not fused) are left out.
        One dataset 55 per frequency line.
    ods_frequency_hz : float or array_like, shape (n_lines,), optional
        Frequency of each ODS line, Hz (needed with ``ods``).
    spectra : bool
        Also write the measured line-of-sight records (dataset 58).
    progress : callable, optional
        ``progress(done, total)`` after each dataset, counting the datasets to write.
    ods_note : str
        What the ODS rests on, in short (the noise of its uncertainty, beams that miss their points):
        ID line 5 of each dataset 55, at most 80 characters ("NONE" when empty).

    Returns
    -------
    dict
        Counts of the datasets written: ``{15: 1, 55: ..., 58: ...}``.

    Notes
    -----
    Each dataset is made when it is written: memory stays at the ODS and one
    dataset, whatever the number of lines and measurements (the measurements are
    read from a campaign file a batch at a time).
    """
    path = v.output_file(path, "UFF file")
    pyuff = import_pyuff()
    nodes = node_numbers(campaign.point_ids)
    if not len(nodes):
        raise InputError("the campaign has no measurement points to export")
    z = freq = None
    if ods is not None:
        z = np.asarray(ods)
        if z.ndim == 2:
            z = z[:, :, None]
        if z.ndim != 3 or z.shape[:2] != (len(nodes), 3):
            raise ShapeMismatchError(
                f"ods must have shape ({len(nodes)}, 3) or ({len(nodes)}, 3, n_lines); got {np.asarray(ods).shape}"
            )
        if ods_frequency_hz is None:
            raise InputError("ods needs ods_frequency_hz (the frequency of each line)")
        freq = np.atleast_1d(v.as_array(ods_frequency_hz, "ods_frequency_hz"))
        if freq.shape != (z.shape[2],):
            raise ShapeMismatchError(f"ods_frequency_hz has {freq.size} values for {z.shape[2]} ODS lines")
        z = np.asarray(z, dtype=complex)  # no copy of a complex ODS (768 MB at 10 000 points x 1600 lines)
    good = None if z is None else np.isfinite(z).all(axis=1)  # (points, lines): fused there
    n_55 = 0 if good is None else int(good.any(axis=0).sum())  # lines with a fused point: one dataset each
    total = 1 + n_55 + (campaign.n_measurements if spectra else 0)
    note = " ".join(str(ods_note).split())[:80] or "NONE"
    datasets = _datasets(pyuff, campaign, nodes, z, good, freq, spectra, note)
    return _write_atomic(pyuff, path, datasets, total, progress)


def _datasets(pyuff, campaign, nodes, z, good, freq, spectra: bool, note: str = "NONE"):
    """The (dataset type, dataset) of :func:`export_uff`, each made when asked for (``good``: fused points)."""
    yield (
        15,
        pyuff.prepare_15(
            node_nums=nodes.tolist(),
            def_cs=[0] * len(nodes),
            disp_cs=[0] * len(nodes),
            color=[1] * len(nodes),
            x=campaign.points[:, 0],
            y=campaign.points[:, 1],
            z=campaign.points[:, 2],
        ),
    )
    if z is not None:
        for k, f in enumerate(freq):
            ok = good[:, k]
            if not ok.any():
                continue
            zk = z[ok, :, k]
            yield (
                55,
                dict(
                    type=55,
                    id1="sldv fused 3D ODS (velocity, mm/s, structure frame)",
                    id2=f"{campaign.name}"[:80] or "NONE",
                    id3=f"frequency {f:.9g} Hz",
                    id4=f"line {k + 1} of {len(freq)}",
                    id5=note,
                    model_type=1,
                    analysis_type=5,
                    data_ch=2,
                    spec_data_type=11,
                    data_type=5,
                    n_data_per_node=3,
                    load_case=1,
                    freq_step_n=k + 1,
                    freq=float(f),
                    node_nums=nodes[ok],
                    r1=zk[:, 0],
                    r2=zk[:, 1],
                    r3=zk[:, 2],
                ),
            )
    if spectra:
        node_of = dict(zip(campaign.point_ids, nodes.tolist()))
        for m in campaign.iter_measurements():
            yield 58, _dataset58(m, node_of[m.point_id], campaign)


def _dataset58(m, node: int, campaign) -> dict:
    if m.kind == "spectrum":
        x, even = _abscissa(np.asarray(m.frequency_hz, float), "frequency_hz")
        data = m.value.astype(complex)
        absc = dict(abscissa_spec_data_type=18, abscissa_axis_lab="frequency", abscissa_axis_units_lab="Hz")
        func_type = 0  # general: a complex amplitude per line, phase relative to the reference channel
    else:
        x, even = np.arange(max(len(m.value), 2)) / m.sample_rate_hz, 1
        data = m.value.astype(float)
        absc = dict(abscissa_spec_data_type=17, abscissa_axis_lab="time", abscissa_axis_units_lab="s")
        func_type = 1
    pl = campaign.placements[m.placement_id]
    inputs = "" if m.inputs is None else f" inputs ({m.inputs[0]:.6g}, {m.inputs[1]:.6g}) {pl.scanner.input_unit}"
    return dict(
        type=58,
        binary=0,
        func_type=func_type,
        rsp_node=int(node),
        rsp_dir=0,
        ref_node=0,
        ref_dir=0,
        id1=f"sldv line-of-sight velocity, placement {m.placement_id}"[:80],
        id2=f"point {m.point_id}{inputs}"[:80],
        id3=f"ldv_sign {pl.ldv_sign:+d}: toward the head positive"[:80],
        id4=(campaign.name or "NONE")[:80],
        id5=(m.time_utc or "NONE")[:80],
        rsp_ent_name=m.placement_id[:10],
        ref_ent_name="REF",
        ordinate_spec_data_type=11,
        ordinate_len_unit_exp=1,
        orddenom_spec_data_type=0,
        ordinate_axis_lab="LOS velocity",
        ordinate_axis_units_lab="mm/s",
        abscissa_spacing=even,
        data=data,
        x=x,
        **absc,
    )


def _write_atomic(pyuff, path: Path, datasets, total: int, progress) -> dict:
    """Write the (type, dataset) pairs one at a time; the counts of each type written."""

    counts = {15: 0, 55: 0, 58: 0}
    with atomic_file(path) as tmp:
        scratch = str(tmp) + ".one"
        try:
            # pyuff re-scans the whole file after every dataset it appends (quadratic in the number of
            # datasets), so each dataset is written alone to a scratch file and the pieces concatenated.
            with open(tmp, "wb") as out:
                for done, (kind, dset) in enumerate(datasets, 1):
                    pyuff.UFF(scratch).write_sets([dset], mode="overwrite")
                    with open(scratch, "rb") as piece:
                        out.write(piece.read())
                    counts[kind] += 1
                    if progress is not None:  # (a scan may append measurements meanwhile: they are exported too)
                        progress(done, max(total, done))
        finally:
            remove_quietly(scratch)
    return counts
