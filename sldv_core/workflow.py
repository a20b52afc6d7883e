"""The steps of a campaign, as the command line runs them: points, registration, aiming, report.

Each ``sldv`` campaign command is a thin shell around one function here, and
``sldv demo`` calls the same functions on the simulated rig, so the demo is an
example of the chain, not a second implementation of it:

- :func:`measurement_points` -- ``sldv campaign new``: points from a geometry
  (its nodes, a CSV, or a grid over its surface), normals from the surface;
- :func:`register_placement` -- ``sldv campaign add-placement``: estimate the
  pose, refuse an implausible fit (:func:`pose_verdict`), store it;
- :func:`aim_placement` -- ``sldv aim``: the scan list of a placement, with
  visibility against the campaign's own mesh;
- :func:`~sldv_core.campaign.fuse_campaign_blocks` and :meth:`~sldv_core.campaign.Campaign.store_fusion`
  -- ``sldv fuse``: fuse block by block, each block stored as it comes;
- :func:`campaign_report` -- ``sldv report``: the demo's report, without the truth.
"""

from __future__ import annotations

import csv
import dataclasses
import datetime as _dt
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from . import validation as v
from .aiming import AimResult, ScanList, aim, make_scan_list
from .campaign import BEAM_SCANNER_NAME, NO_LDV_NOISE, Campaign, Placement
from .exceptions import FileFormatError, ImplausiblePoseError, InputError
from .fusion import FusionResult, fusion_summary
from .geometry import Geometry, TriangleMesh, closest_face
from .pose import Pose, PoseOptions, PoseResult, Scanner, TargetSet, estimate_pose, pose_error, pose_table
from .version import __version__

__all__ = [
    "measurement_points",
    "PointsTable",
    "read_points_table",
    "read_points_csv",
    "grid_points",
    "grid_point_count",
    "GRID_MAX_SAMPLES",
    "pose_verdict",
    "register_placement",
    "aim_placement",
    "aim_lines",
    "stored_placement_row",
    "campaign_report",
    "MAX_RESIDUAL_MM",
]

# Without a known input noise, a fit whose targets lie farther than this from their beams (rms) is refused.
MAX_RESIDUAL_MM = 2.0
# With a known input noise: the chi-square test of the residuals at this false-alarm probability.
CHI2_ALPHA = 1e-6


# ---------------------------------------------------------------------- points
@dataclass(frozen=True)
class PointsTable:
    """Points read from a CSV file (:func:`read_points_table`).

    Attributes
    ----------
    ids : list of str
        The file's ids, or ``"1"``, ``"2"``... when it has none.
    xyz : ndarray, shape (n, 3)
        Coordinates (mm).
    normals : ndarray, shape (n, 3), or None
        Unit normals, when the file gives nx, ny, nz.
    """

    ids: list
    xyz: np.ndarray
    normals: np.ndarray | None


_ROW = "[id,]x,y,z[,nx,ny,nz]"


def _numeric(cells) -> bool:
    try:
        [float(c) for c in cells]
        return True
    except ValueError:
        return False


def _columns(rows: list, p: Path):
    """(data rows, number of the first, id column or None, x/y/z columns, nx/ny/nz columns or None)."""
    if not _numeric(rows[0]) and not _numeric(rows[0][1:]):  # a header: the columns by name
        header = [c.strip().lower() for c in rows[0]]
        missing = [c for c in ("x", "y", "z") if c not in header]
        if missing:
            raise FileFormatError(
                f"{p}: the header has no column {missing[0]!r} (need x, y, z; id and nx, ny, nz are optional)"
            )
        id_col = next((header.index(c) for c in ("id", "point_id", "name") if c in header), None)
        ncols = [header.index(c) for c in ("nx", "ny", "nz")] if all(c in header for c in ("nx", "ny", "nz")) else None
        return rows[1:], 2, id_col, [header.index(c) for c in ("x", "y", "z")], ncols
    width = len(rows[0])
    if width not in (3, 4, 6, 7):
        raise FileFormatError(f"{p}, row 1: expected {_ROW}; got {len(rows[0])} columns")
    first = 1 if width in (4, 7) else 0
    return (
        rows,
        1,
        (0 if first else None),
        [first, first + 1, first + 2],
        ([first + 3, first + 4, first + 5] if width - first == 6 else None),
    )


def read_points_table(path: str | os.PathLike) -> PointsTable:
    """Points from a CSV file of ``[id,]x,y,z[,nx,ny,nz]`` rows (mm; blank lines and '#' comments skipped).

    A first row that is not numbers is a header, and the columns are then found
    by name: ``x``, ``y``, ``z``, and optionally ``id`` (or ``point_id``,
    ``name``) and ``nx``, ``ny``, ``nz``. Without a header, 3 or 6 columns have
    no id, 4 or 7 start with one.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "pts.csv"
    >>> _ = p.write_text("id,x,y,z,nx,ny,nz\\n# a comment\\nA1,0,0,0,0,0,2\\nA2,10,0,0.5,0,0,1\\n")
    >>> t = read_points_table(p)
    >>> t.ids, t.xyz.tolist(), t.normals.tolist()
    (['A1', 'A2'], [[0.0, 0.0, 0.0], [10.0, 0.0, 0.5]], [[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    >>> _ = p.write_text("1,2,3\\n4,5,6\\n")
    >>> read_points_table(p).ids
    ['1', '2']
    """
    p = Path(path)
    if p.is_dir():
        raise FileFormatError(f"{p}: is a directory, not a points file")
    text = v.read_text(p, "points file")
    rows = list(csv.reader(s for s in text.splitlines() if s.strip() and not s.lstrip().startswith("#")))
    if not rows:
        raise FileFormatError(f"{p}: empty points file (need rows of {_ROW})")
    rows, row0, id_col, cols, ncols = _columns(rows, p)
    ids, xyz, nrm = [], [], []
    for k, r in enumerate(rows, start=row0):
        try:
            xyz.append([float(r[c]) for c in cols])
            if ncols is not None:
                nrm.append([float(r[c]) for c in ncols])
        except (ValueError, IndexError):
            raise FileFormatError(f"{p}, row {k}: expected {_ROW} numbers (mm); got {','.join(r)!r}") from None
        ids.append(r[id_col].strip() if id_col is not None else str(len(ids) + 1))
    if not xyz:
        raise FileFormatError(f"{p}: no points after the header")
    xyz = np.array(xyz, dtype=float)
    normals = None if ncols is None else np.array(nrm, dtype=float)
    if not np.isfinite(xyz).all() or (normals is not None and not np.isfinite(normals).all()):
        raise FileFormatError(f"{p}: the points contain NaN or infinity")
    if normals is not None:
        length = np.linalg.norm(normals, axis=1)
        if (length == 0).any():
            k = int(np.flatnonzero(length == 0)[0])
            raise FileFormatError(f"{p}: point {ids[k]!r} has a zero normal")
        normals = normals / length[:, None]
    return PointsTable(ids, xyz, normals)


def read_points_csv(path: str | os.PathLike) -> tuple[list, np.ndarray]:
    """Point ids and coordinates (n, 3) of a points CSV file (see :func:`read_points_table`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "pts.csv"
    >>> _ = p.write_text("id,x,y,z\\n# a comment\\nA1,0,0,0\\nA2,10,0,0.5\\n")
    >>> ids, xyz = read_points_csv(p)
    >>> ids, xyz.tolist()
    (['A1', 'A2'], [[0.0, 0.0, 0.0], [10.0, 0.0, 0.5]])
    """
    t = read_points_table(path)
    return t.ids, t.xyz


#: The most surface samples a grid draws (so the most points it can have).
GRID_MAX_SAMPLES = 5_000_000
_GRID_CHUNK = 500_000  # samples drawn at a time, so that progress can be said


def _grid_samples(mesh: TriangleMesh, h: float) -> int:
    return int(min(max(16 * float(mesh.face_areas().sum()) / h**2, 64), GRID_MAX_SAMPLES))


def grid_point_count(mesh: TriangleMesh, spacing_mm: float) -> int:
    """About how many points :func:`grid_points` makes, without making them (the area over the spacing squared).

    Parameters
    ----------
    mesh : TriangleMesh
        The surface.
    spacing_mm : float
        The grid's spacing.

    Returns
    -------
    int
        The estimate: a flat surface gets about that many; never more than the samples drawn.

    Examples
    --------
    >>> plate = TriangleMesh([[0, 0, 0], [1000, 0, 0], [1000, 1000, 0], [0, 1000, 0]], [[0, 1, 2], [0, 2, 3]])
    >>> grid_point_count(plate, 10.0), grid_point_count(plate, 0.01)
    (10000, 5000000)
    """
    h = v.positive(spacing_mm, "grid spacing (mm)")
    if mesh is None or mesh.n_faces == 0:
        return 0
    return int(min(np.ceil(float(mesh.face_areas().sum()) / h**2), _grid_samples(mesh, h)))


def grid_points(
    mesh: TriangleMesh,
    spacing_mm: float,
    *,
    seed: int = 0,
    progress: Callable[[int, int], object] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Points about ``spacing_mm`` apart over a mesh's surface, with the normal of the triangle each lies on.

    The surface is sampled densely (area-weighted, seeded), then one sample is
    kept per cube of side ``spacing_mm``: the one nearest the cube's centre.
    ``progress(samples_done, n_samples)`` is called as the samples are drawn.

    Returns
    -------
    points : ndarray, shape (n, 3)
    normals : ndarray, shape (n, 3)

    Examples
    --------
    >>> plate = TriangleMesh([[0, 0, 0], [100, 0, 0], [100, 50, 0], [0, 50, 0]], [[0, 1, 2], [0, 2, 3]])
    >>> pts, nrm = grid_points(plate, 10.0)
    >>> 40 <= len(pts) <= 60, float(np.abs(nrm[:, 2]).min())
    (True, 1.0)
    """
    h = v.positive(spacing_mm, "grid spacing (mm)")
    if mesh is None or mesh.n_faces == 0:
        raise InputError("a grid needs a surface mesh; this geometry has none (use the nodes or a points file)")
    area = mesh.face_areas()
    total = float(area.sum())
    n_samples = _grid_samples(mesh, h)
    rng = np.random.default_rng(seed)
    face = rng.choice(mesh.n_faces, size=n_samples, p=area / total)
    r1, r2 = rng.random(n_samples), rng.random(n_samples)
    flip = r1 + r2 > 1
    r1[flip], r2[flip] = 1 - r1[flip], 1 - r2[flip]
    pts = np.empty((n_samples, 3))
    for a in range(0, n_samples, _GRID_CHUNK):  # a chunk at a time: bounded temporaries, and progress
        b = min(a + _GRID_CHUNK, n_samples)
        tri = mesh.vertices[mesh.faces[face[a:b]]]
        pts[a:b] = tri[:, 0] + r1[a:b, None] * (tri[:, 1] - tri[:, 0]) + r2[a:b, None] * (tri[:, 2] - tri[:, 0])
        if progress is not None:
            progress(b, n_samples)
    cell = np.floor(pts / h).astype(np.int64)
    dist = np.linalg.norm(pts - (cell + 0.5) * h, axis=1)
    order = np.lexsort((dist, cell[:, 2], cell[:, 1], cell[:, 0]))
    c = cell[order]
    first = np.ones(len(c), dtype=bool)
    first[1:] = np.any(c[1:] != c[:-1], axis=1)
    keep = order[first]
    return pts[keep], mesh.face_normals()[face[keep]]


def measurement_points(
    geometry: Geometry,
    *,
    points_csv: str | os.PathLike | None = None,
    from_nodes: bool = False,
    grid_mm: float | None = None,
    progress: Callable[[int, int], object] | None = None,
) -> tuple[list[str], np.ndarray, np.ndarray | None]:
    """The measurement points of a new campaign: ids, coordinates (mm) and normals from the surface.

    Exactly one of ``points_csv`` (``[id,]x,y,z[,nx,ny,nz]``, see
    :func:`read_points_table`), ``from_nodes`` (the geometry's nodes, ids =
    node numbers) or ``grid_mm`` (a grid over the surface). Normals are the
    file's when it gives them, else those of the nearest surface triangle, or
    at nodes the mean of their triangles' (None for a wireframe). ``progress``
    goes to :func:`grid_points`.

    Returns
    -------
    ids : list of str
    points : ndarray, shape (n, 3)
    normals : ndarray, shape (n, 3), or None
    """
    chosen = [points_csv is not None, bool(from_nodes), grid_mm is not None]
    if sum(chosen) != 1:
        raise InputError("give exactly one of: a points CSV, the geometry's nodes, or a grid spacing")
    mesh = geometry.mesh
    if grid_mm is not None:
        pts, nrm = grid_points(mesh, grid_mm, progress=progress)
        return [str(k) for k in range(1, len(pts) + 1)], pts, nrm
    if from_nodes:
        ids = [str(int(n)) for n in geometry.node_ids]
        pts = np.asarray(geometry.nodes, dtype=float)
        if not len(ids):
            raise InputError(f"{geometry.source}: the geometry has no nodes")
    else:
        table = read_points_table(points_csv)
        ids, pts = table.ids, table.xyz
        if table.normals is not None:  # the user's own normals win over the surface's
            return ids, pts, table.normals
    if mesh is None or mesh.n_faces == 0:
        return ids, pts, None
    if from_nodes and len(mesh.vertices) == len(pts) and np.array_equal(mesh.vertices, pts):
        return ids, pts, mesh.vertex_normals()  # a node's normal: the mean of its triangles'

    faces, _ = closest_face(mesh, pts)
    return ids, pts, mesh.face_normals()[faces]


# ---------------------------------------------------------------------- registration
def pose_verdict(
    result: PoseResult, *, input_sigma: float | ArrayLike | None = None, max_residual_mm: float = MAX_RESIDUAL_MM
) -> str:
    """Why a pose fit is implausible, or "" when it is plausible.

    First the result's own verdict (``PoseResult.plausible`` and
    ``implausible_reason``: a gross mismatch of coordinates and inputs). Then,
    finer: with a known input noise
    ``input_sigma``, the chi-square test of the residuals (2 per target used,
    6 pose parameters; false-alarm probability 1e-6); without one, the rms
    distance of the targets from their beams against ``max_residual_mm``.
    More than half the targets set aside as outliers is implausible too.
    """
    if not getattr(result, "plausible", True):
        return str(getattr(result, "implausible_reason", "") or "implausible fit")
    used = ~np.asarray(result.outlier, dtype=bool)
    n_used = int(used.sum())
    if n_used < len(used) / 2:
        return f"{len(used) - n_used} of {len(used)} targets were set aside as outliers ({', '.join(result.excluded)})"
    unit = result.scanner.input_unit
    if input_sigma is not None:
        sig = np.broadcast_to(np.asarray(input_sigma, dtype=float), (2,))
        r = np.asarray(result.residual_input)[used] / sig
        chi2 = float((r**2).sum())
        dof = 2 * n_used - 6
        if dof > 0 and stats.chi2.sf(chi2, dof) < CHI2_ALPHA:
            return (
                f"residuals too large for the input noise: rms residual {result.rms_residual_input:.3g} {unit} "
                f"is {np.sqrt(chi2 / (2 * n_used)):.3g} times the input sigma (chi-square {chi2:.4g} "
                f"on {dof} dof)"
            )
        return ""
    rms_mm = float(np.sqrt(np.mean(np.asarray(result.residual_mm)[used] ** 2)))
    if rms_mm > max_residual_mm:
        return (
            f"targets lie {rms_mm:.3g} mm (rms) from their beams, more than {max_residual_mm:g} mm "
            f"(rms residual {result.rms_residual_input:.3g} {unit})"
        )
    return ""


def register_placement(
    campaign: Campaign,
    scanner: Scanner,
    targets: TargetSet,
    *,
    placement_id: str | None = None,
    input_sigma: float | ArrayLike | None = None,
    max_residual_mm: float = MAX_RESIDUAL_MM,
    force: bool = False,
    ldv_sign: int = 1,
    true_pose: Pose | None = None,
    meta: dict | None = None,
) -> tuple[str, PoseResult, str]:
    """Estimate a placement's pose from its targets and store it; refuse an implausible fit unless ``force``.

    Returns
    -------
    placement_id : str
    result : PoseResult
    verdict : str
        "" for a plausible fit, else why it is not (stored anyway with ``force``).

    Raises
    ------
    ImplausiblePoseError
        The fit is implausible (see :func:`pose_verdict`) and ``force`` is false; nothing is
        stored, the error's ``result`` is the fit.
    """
    if placement_id is not None and str(placement_id) in campaign.placements:
        raise InputError(f"placement id {str(placement_id)!r} already exists")
    fit = PoseOptions(input_sigma=input_sigma)
    res = estimate_pose(scanner, targets.points, targets.inputs, names=targets.names, options=fit)
    verdict = pose_verdict(res, input_sigma=input_sigma, max_residual_mm=max_residual_mm)
    if verdict and not force:
        raise ImplausiblePoseError(
            f"implausible pose fit: {verdict}; check the targets (or store it anyway with --force)", result=res
        )
    info = dict(meta or {})
    if verdict:
        info["forced_despite"] = verdict
    pid = campaign.add_placement(
        scanner, targets=targets, pose=res, true_pose=true_pose, placement_id=placement_id, ldv_sign=ldv_sign, meta=info
    )
    return pid, res, verdict


# ---------------------------------------------------------------------- aiming
def aim_placement(
    campaign: Campaign,
    placement_id: str,
    *,
    max_incidence_deg: float = 75.0,
    engine: str = "auto",
    progress: Callable[[int, int], None] | None = None,
) -> tuple[AimResult, ScanList]:
    """Aim a registered placement at every measurement point, against the campaign's own mesh.

    ``progress(k, n)`` follows the visibility check, as :func:`~sldv_core.aiming.aim` reports it.

    Returns
    -------
    AimResult, ScanList
    """
    if str(placement_id) not in campaign.placements:
        known = ", ".join(campaign.placements) or "none"
        raise InputError(f"no placement {str(placement_id)!r} in this campaign (placements: {known})")
    pl = campaign.placements[str(placement_id)]
    if pl.pose is None:
        raise InputError(f"placement {pl.placement_id!r} has no estimated pose; register it first")
    if not len(campaign.point_ids):
        raise InputError("the campaign has no measurement points")
    ar = aim(
        pl.scanner,
        pl.pose,
        campaign.points,
        normals=campaign.normals,
        mesh=campaign.mesh,
        max_incidence_deg=max_incidence_deg,
        engine=engine,
        progress=progress,
    )
    scan = make_scan_list(ar, campaign.point_ids)
    # the list says what it was made for: sldv scan refuses it for another placement or campaign
    return ar, dataclasses.replace(scan, placement_id=str(placement_id), campaign=campaign.identity())


def aim_lines(placement_id: str, ar: AimResult) -> str:
    """One line on an aim: how many points are usable, why the others are not, the input and incidence span."""
    inc = ar.incidence_deg[ar.ok] if ar.ok.any() else np.array([np.nan])
    why = {
        "hidden behind the structure": int((~ar.visible).sum()),
        "outside the scanner limits": int((~ar.within_limits).sum()),
        "grazing": int((ar.incidence_deg > ar.max_incidence_deg).sum()),
    }
    skipped = ", ".join(f"{k} {w}" for w, k in why.items() if k)
    text = f"{placement_id}: {int(ar.ok.sum())} of {len(ar)} points ok" + (f" ({skipped})" if skipped else "")
    if len(ar):
        text += (
            f"; inputs within [{ar.inputs[:, 0].min():.2f}, {ar.inputs[:, 0].max():.2f}] x "
            f"[{ar.inputs[:, 1].min():.2f}, {ar.inputs[:, 1].max():.2f}] {ar.input_unit}"
        )
    if np.isfinite(inc).any():
        text += f"; incidence {np.nanmin(inc):.1f}-{np.nanmax(inc):.1f} deg"
    return text


# ---------------------------------------------------------------------- report
def stored_placement_row(placement: Placement, truth: Pose | None = None) -> dict:
    """A :func:`~sldv_core.pose.pose_table` row from a stored placement (its pose diagnostics)."""

    d = placement.diagnostics or {}
    pose = placement.pose
    std = np.asarray(d.get("std") or [np.nan] * 6, dtype=float)
    if not d.get("std") and pose is not None and pose.covariance is not None:
        # a pose stored without a fit's diagnostics (imported from beam directions) keeps its covariance
        std = np.sqrt(np.clip(np.diag(pose.covariance), 0.0, None))
    targets = d.get("targets") or []
    err = (
        pose_error(pose, truth)
        if truth is not None
        else {"translation_mm": np.nan, "rotation_deg": np.nan, "mahalanobis": np.nan}
    )
    return {
        "placement": placement.placement_id,
        "targets": sum(1 for t in targets if not t.get("outlier")),
        "rms": float(d.get("rms_residual_input", np.nan)),
        "T": np.asarray(pose.translation, dtype=float),
        "T_std": std[3:],
        "rot_std_deg": float(np.degrees(np.linalg.norm(std[:3]))),
        "dT": err["translation_mm"],
        "dR": err["rotation_deg"],
        "maha": err["mahalanobis"],
    }


def campaign_report(
    campaign: Campaign,
    fusion: FusionResult,
    *,
    truth: ArrayLike | None = None,
    title: str = "sldv campaign report",
    header: Iterable[str] = (),
    aim_text: Iterable[str] = (),
    files: Iterable[str] = (),
) -> str:
    """The text report of a fused campaign: placements, aiming, fusion (and the error against ``truth``).

    ``header``, ``aim_text`` and ``files`` are extra lines for those sections
    (the demo adds the simulation's details and the truth's poses).
    """

    pls = [campaign.placements[p] for p in campaign.placements]
    rows = [stored_placement_row(p, p.true_pose if truth is not None else None) for p in pls]
    n_meas = getattr(campaign, "n_measurements", None)
    if n_meas is None:
        n_meas = len(campaign.measurements)
    text, _ = fusion_summary(fusion, truth, point_ids=campaign.point_ids)
    lines = [
        title,
        "=" * len(title),
        f"sldv {__version__}, {_dt.datetime.now(_dt.timezone.utc):%Y-%m-%d %H:%M:%S} UTC",
        *header,
        "",
        f"campaign: {campaign.name or '(unnamed)'}; {len(campaign.point_ids)} measurement points, "
        f"{len(pls)} placements, {n_meas} measurements",
        "LDV sign (+1: motion toward the head reads positive): "
        + ", ".join(f"{p.placement_id} {p.ldv_sign:+d}" for p in pls),
        "",
        "Head placements (pose method ml"
        + (
            "; placements imported with beam directions: where their beams meet"
            if any(p.scanner.name == BEAM_SCANNER_NAME for p in pls)
            else ""
        )
        + ("; dT, dR = error of the estimate vs the true pose;" if truth is not None else ")"),
        *(
            ["Mahal. = Mahalanobis distance of the 6-vector pose error under the estimated covariance)"]
            if truth is not None
            else []
        ),
        pose_table(rows),
    ]
    if aim_text:
        lines += ["", *aim_text]
    freq = getattr(fusion, "frequency_hz", None)
    at = (
        ""
        if freq is None or not len(freq)
        else (
            f" at {freq[0]:g} Hz"
            if len(freq) == 1
            else f", {len(freq)} lines {freq[0]:g}-{freq[-1]:g} Hz (first shown)"
        )
    )
    notes = tuple(getattr(fusion, "notes", ()))
    if NO_LDV_NOISE in notes or getattr(fusion, "ldv_noise", "given") == "none":
        weights = "equal weights, uncertainty from the pose covariances only"
    elif getattr(fusion, "ldv_noise", "given") == "estimated":
        sigma, dof = fusion.ldv_sigma_estimate_mm_s, fusion.ldv_sigma_dof
        weights = (
            f"equal weights, uncertainty from the LDV noise estimated from the residuals (sigma {sigma:.3g} mm/s, "
            f"{dof} degrees of freedom) and the pose covariances"
        )
    else:
        weights = "weighted least squares, uncertainty from LDV noise and pose covariances"

    lines += [
        "",
        f"Fusion ({len(fusion.sign)} placements{at}, {weights})",
        *(f"note: {n}" for n in notes),
        text,
    ]
    if files:
        lines += ["", "Files", *files]
    return "\n".join(lines) + "\n"
