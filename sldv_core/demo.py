"""The whole chain on the simulated rig, against the known truth: what ``sldv demo`` runs.

A cantilever plate vibrates with a known 3D operational deflection shape; one scanning head is set
up in turn at three placements. For each: registration on 7 targets, aiming at the measurement grid
(with a visibility check when VTK is installed) and the scan, each measurement appended to the
campaign file as it arrives. Then fusion into the 3D ODS with its uncertainty, a UFF export, a text
report and, when an ODS renderer is installed, a picture.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from . import plugins  # load_renderer looked up when called: a test may stand in for it
from .atomic import atomic_write_text
from .campaign import Campaign, fuse_campaign
from .exceptions import InputError, SLDVError
from .fusion import FusionResult, fusion_summary
from .geometry import export_uff, ray_engine
from .progress import Progress
from .sim import SimulatedRig
from .validation import output_folder
from .version import __version__
from .workflow import aim_lines, aim_placement, campaign_report, register_placement, stored_placement_row

__all__ = ["run_demo", "render_picture", "DEMO_NAME", "PICTURE_NAME", "NO_RENDERER_NOTE"]

PICTURE_NAME = "ods.png"
NO_RENDERER_NOTE = "ODS picture: not rendered (no ODS renderer installed; pip install 'sldv[pyvista]')"


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def render_picture(
    path: Path, *, campaign: Campaign, fusion: FusionResult, frequency_hz: float, renderer: str = "pyvista"
) -> tuple[Path | None, str]:
    """Render the fused ODS with the installed renderer, and say how that went.

    The renderer is found through the ``sldv.renderers`` entry points (sldv_core
    never imports the plugin). Whatever goes wrong in the renderer is reported in
    the line, not raised: the picture is the demo's last and least vital output.

    Parameters
    ----------
    path : Path
        The picture to write (``ods.png``).
    campaign : Campaign
        The demo's campaign: its mesh, points and placements are drawn.
    fusion : FusionResult
        The fused ODS to draw (its first line when it has several).
    frequency_hz : float
        The ODS's frequency, Hz, for the title.
    renderer : str
        Entry-point name of the renderer (:func:`sldv_core.plugins.load_renderer`).

    Returns
    -------
    path : Path or None
        The picture written, or None when none was.
    line : str
        The report's line about the picture (written, no renderer, or why it failed).
    """

    try:
        render = plugins.load_renderer(renderer)
    except Exception as exc:  # a broken plugin: say so and carry on
        return None, f"ODS picture: not rendered (renderer {renderer!r} failed to load: {_one_line(exc)})"
    if render is None:
        return None, NO_RENDERER_NOTE
    vel = fusion.velocity if fusion.velocity.ndim == 2 else fusion.velocity[:, :, 0]
    try:
        written = render(
            path,
            mesh=campaign.mesh,
            points=campaign.points,
            velocity=vel,
            frequency_hz=frequency_hz,
            heads=[pl.pose for pl in campaign.placements.values()],
            head_labels=list(campaign.placements),
            phase_deg=0.0,
            title=f"sldv demo: fused ODS at {frequency_hz:g} Hz, real part at phase 0 deg "
            f"({int(fusion.fused.sum())}/{len(vel)} points)",
        )
    except Exception as exc:  # the renderer failed (no OpenGL, a bug...): the rest of the demo stands
        return None, f"ODS picture: not rendered (renderer {renderer!r} failed: {_one_line(exc)})"
    written = Path(written) if written is not None else Path(path)
    return written, f"ODS picture: {written}"


DEMO_NAME = "sldv demo: simulated cantilever plate"


def _refuse_a_users_campaign(path: Path) -> None:
    """The demo replaces its own campaign from an earlier run, never one that a user made."""

    if not path.exists():
        return
    try:
        c = Campaign.open(path, readonly=True)
        name = c.name
        c.close()
    except SLDVError:
        name = None
    if name != DEMO_NAME:
        raise InputError(
            f"{path}: is not a campaign that sldv demo made; the demo would replace it: give another --out"
        )


def run_demo(
    out: Path, *, seed: int = 0, n_points: int = 150, progress: Progress | None = None, picture: bool = True
) -> dict:
    """Run the demo's pipeline (``sldv demo``) on the simulated rig.

    The steps are the library calls of the campaign command line
    (:mod:`sldv_core.workflow`, :func:`~sldv_core.campaign.fuse_campaign` and
    :meth:`~sldv_core.campaign.Campaign.store_fusion`,
    :func:`~sldv_core.geometry.export_uff`); only the scan is simulated instead of
    driven over Modbus.

    Parameters
    ----------
    out : Path
        Folder for the outputs (created if needed; a user's campaign in it is not overwritten).
    seed : int
        Seed of the simulated rig and its noise.
    n_points : int
        Measurement points on the plate.
    progress : Progress, optional
        Where to report the stages (silent when None).
    picture : bool
        Render ``ods.png`` with the installed renderer (if any).

    Returns
    -------
    dict
        ``report`` (the text), ``report_path``, ``campaign_path``, ``uff_path``, ``picture_path``,
        and the numbers behind the report: ``fusion``, ``truth``, ``fusion_stats``, ``pose_rows``,
        ``wall_time_s``, with the loaded ``campaign`` and the ``rig``.
    """

    t0 = time.perf_counter()
    prog = progress or Progress(None)

    out = output_folder(out)
    _refuse_a_users_campaign(out / "campaign.sldv")
    rig = SimulatedRig.default(seed=seed, n_points=n_points)
    n_stages = 6
    prog.stage(
        f"[1/{n_stages}] simulated rig: cantilever plate 300 x 200 x 5 mm in its clamp, "
        f"{rig.mesh.n_faces} triangles, {len(rig.point_ids)} points, ODS at {rig.frequency_hz:g} Hz, "
        f"{len(rig.heads)} head placements (seed {seed})"
    )
    camp_path = out / "campaign.sldv"
    camp = Campaign.create(
        camp_path,
        overwrite=True,
        name=DEMO_NAME,
        description=f"simulated by sldv {__version__} with seed {seed}",
        mesh=rig.mesh,
        point_ids=rig.point_ids,
        points=rig.measurement_points,
        normals=rig.normals,
        meta={
            "reference_channel": "excitation force, N (the phase reference)",
            "frequency_hz": rig.frequency_hz,
            "seed": seed,
            "input_sigma_V": rig.input_sigma,
            "ldv_sigma_mm_s": rig.ldv_sigma_mm_s,
        },
    )
    camp.close()  # what `sldv campaign new` leaves; the steps below open the file as the commands do
    camp = Campaign.open(camp_path)
    engine = ray_engine()
    aims, pids = [], []
    stage = 2
    with camp:
        for k, true_pose in enumerate(rig.heads):
            targets = rig.register(k)
            # sldv campaign add-placement, then sldv aim
            pid, res, _ = register_placement(
                camp, rig.scanner, targets, input_sigma=rig.input_sigma, true_pose=true_pose, meta={"simulated": True}
            )
            ar, scan = aim_placement(camp, pid, engine=engine)
            vis = (
                "visibility checked with VTK"
                if engine == "vtk"
                else "visibility checked with numpy ray casting (pip install vtk: faster on big meshes)"
            )
            prog.stage(
                f"[{stage}/{n_stages}] placement {pid}: registered on {len(targets)} targets "
                f"(rms residual {res.rms_residual_input:.2g} V); aimed: {len(scan)} of "
                f"{len(rig.point_ids)} points ok, {vis}"
            )
            # The scan (sldv scan, here simulated): each reading is durable before the next.
            done = camp.measured_points(pid)
            for j, (point_id, inputs) in enumerate(zip(scan.point_ids, scan.inputs), start=1):
                if point_id not in done:
                    value = rig.measure_los(k, inputs[None, :])
                    camp.append_measurement(
                        pid, point_id, value, frequency_hz=[rig.frequency_hz], reference=[1.0 + 0.0j], inputs=inputs
                    )
                prog.count(f"scan {pid}", j, len(scan))
            aims.append(ar)
            pids.append(pid)
            stage += 1

    prog.stage(f"[{stage}/{n_stages}] fusion: reloading {camp_path.name} and fusing {len(pids)} placements")
    with Campaign.open(camp_path) as stored:  # sldv fuse: ldv_sigma_mm_s from the campaign's meta, stored in the file
        fusion = stored.store_fusion(fuse_campaign(stored))
    loaded = Campaign.load(camp_path)
    truth = rig.velocity(loaded.points)
    _, fusion_stats = fusion_summary(fusion, truth, point_ids=loaded.point_ids)
    stage += 1

    uff_path = out / "campaign.uff"
    try:
        counts = export_uff(uff_path, loaded, ods=fusion.velocity, ods_frequency_hz=fusion.frequency_hz)
        shown = ", ".join(f"{k}: {n}" for k, n in counts.items() if n)
        uff_line = f"UFF export: {uff_path.name} (datasets {shown})"
    except Exception as exc:  # pyuff missing (InputError) or failing: the rest of the demo still stands
        uff_path = None
        uff_line = f"UFF export: not written ({exc})"
    if picture:
        picture_path, picture_line = render_picture(
            out / PICTURE_NAME, campaign=loaded, fusion=fusion, frequency_hz=rig.frequency_hz
        )
    else:
        picture_path, picture_line = None, "ODS picture: not rendered (--no-picture)"
    prog.stage(f"[{stage}/{n_stages}] {uff_line}; {picture_line}")

    wall = time.perf_counter() - t0
    report = campaign_report(
        loaded,
        fusion,
        truth=truth,
        title="sldv demo report",
        header=[
            f"seed {seed}",
            "",
            f"structure: cantilever aluminium plate 300 x 200 x 5 mm in a clamp block; mesh of "
            f"{rig.mesh.n_faces} triangles; {len(rig.point_ids)} measurement points on the top face",
            f"truth: analytic ODS at {rig.frequency_hz:g} Hz (first bending + torsion + in-plane components), "
            f"max |v| {np.abs(truth).max():.4g} mm/s",
            f"noise: registration inputs sigma {rig.input_sigma:g} V per axis; LDV sigma {rig.ldv_sigma_mm_s:g} mm/s "
            "(real and imaginary parts)",
        ],
        aim_text=[
            "Aiming" + ("" if engine == "vtk" else " (visibility by numpy ray casting: vtk is not installed)"),
            *(aim_lines(pid, ar) for pid, ar in zip(pids, aims)),
        ],
        files=[
            f"campaign file: {camp_path} ({len(loaded.measurements)} measurements)",
            uff_line,
            picture_line,
            f"wall time: {wall:.2f} s",
        ],
    )
    rows = [stored_placement_row(loaded.placements[p], loaded.placements[p].true_pose) for p in pids]
    report_path = out / "report.txt"

    atomic_write_text(report_path, report)
    prog.stage(f"done in {wall:.1f} s: report {report_path}")
    return {
        "report": report,
        "report_path": report_path,
        "campaign_path": camp_path,
        "uff_path": uff_path,
        "picture_path": picture_path,
        "fusion": fusion,
        "truth": truth,
        "fusion_stats": fusion_stats,
        "pose_rows": rows,
        "wall_time_s": wall,
        "campaign": loaded,
        "rig": rig,
    }
