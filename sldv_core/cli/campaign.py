"""Create a campaign file and register its head placements.

  sldv campaign new RUN.sldv --geometry FILE [--units U] (--points CSV | --points-from-nodes | --grid MM)
creates RUN.sldv with the structure's surface mesh and the measurement points:
from a CSV ([id,]x,y,z[,nx,ny,nz] rows in mm, an optional header naming the
columns), the geometry's own nodes (ids = node numbers), or a grid over the
surface about MM apart. Each point's normal is the CSV's when it gives one,
else that of the nearest surface triangle (none for a wireframe geometry).

  sldv campaign add-placement RUN.sldv --id P1 --targets P1_targets.csv (--scanner head.toml | --preset NAME)
estimates the head's pose from its registration targets (name,x,y,z,vx,vy,
as `sldv register-targets` writes them), prints the fit and stores it. A fit
that is implausible (residuals far beyond the input noise given with
--input-sigma, or targets farther than --max-residual mm from their beams,
or most targets set aside as outliers) is refused unless --force.

  sldv campaign remove-placement RUN.sldv --id P1 [--yes]
removes placement P1, its pose and all its measurements in one transaction; a
stored fusion that used it is removed too (fuse again). It asks first (y/N) on
a terminal; without one (a script, a pipe) it refuses unless --yes.

Examples:
  sldv campaign new run.sldv --geometry plate.unv --points-from-nodes
  sldv campaign new run.sldv --geometry plate.stl --units m --grid 20
  sldv campaign add-placement run.sldv --id P1 --targets P1_targets.csv --preset chen-zhu-2016 --separation 34.5
  sldv campaign add-placement run.sldv --id P2 --targets P2_targets.csv --scanner head.toml --input-sigma 0.002
  sldv campaign remove-placement run.sldv --id P2 --yes
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from ..exceptions import ImplausiblePoseError, InputError
from ..pose import PRESETS
from . import note
from ._campaign_import import add_import_parser
from ._options import add_node_frames, positive, say_notes
from ._sizes import add_size_arguments

NAME = "campaign"
HELP = (
    "create a campaign file (new), register head placements in it (add-placement), remove one "
    "(remove-placement), or import another instrument's readings (import)"
)


def FILE_ROLES(args):  # noqa: N802 (the registry's name for it)
    """new writes the campaign (the geometry and points are read); the others change it in place."""
    if getattr(args, "action", None) == "new":
        return ("geometry", "points"), ("campaign",)
    if getattr(args, "action", None) == "import":
        return ("file", "beams"), ()
    return ("targets", "scanner"), ()


def add_arguments(p) -> None:
    sub = p.add_subparsers(dest="action", metavar="ACTION", required=True)
    new = sub.add_parser(
        "new",
        help="create a campaign file from a geometry and measurement points",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    new.add_argument("campaign", metavar="RUN.sldv", help="campaign file to create")
    new.add_argument(
        "--geometry",
        required=True,
        metavar="FILE",
        help="structure geometry (.uff/.unv, .stl, .obj, .ply, .vtk, .vtp, .vtu)",
    )
    new.add_argument("--units", choices=("mm", "m", "in"), help="units of the geometry file (overrides the file)")
    add_node_frames(new)
    new.add_argument(
        "--off-surface",
        choices=("leave", "measure"),
        default="leave",
        help="with --points-from-nodes, nodes on no surface: left out (the default) or measured without an "
        "incidence check",
    )
    pts = new.add_mutually_exclusive_group(required=True)
    pts.add_argument(
        "--points",
        metavar="CSV",
        help="measurement points: [id,]x,y,z[,nx,ny,nz] (mm; normals from the file if given, else from the surface)",
    )
    pts.add_argument("--points-from-nodes", action="store_true", help="measure at the geometry's nodes")
    pts.add_argument(
        "--grid",
        type=positive("mm"),
        metavar="SPACING_MM",
        help="a grid of points over the surface, this far apart (%(type)s)",
    )
    new.add_argument("--name", default="", help="campaign name (default: the file's stem)")
    new.add_argument("--overwrite", action="store_true", help="replace an existing file")
    add_size_arguments(new, "make")
    new.set_defaults(action_func=run_new)

    add = sub.add_parser(
        "add-placement",
        help="estimate a head placement's pose from its targets and store it",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add.add_argument("campaign", metavar="RUN.sldv", help="campaign file")
    add.add_argument("--id", required=True, dest="placement_id", metavar="ID", help="placement id, e.g. P1")
    add.add_argument(
        "--targets", required=True, metavar="TARGETS.csv", help="registration targets: name,x,y,z,vx,vy[,range0]"
    )
    src = add.add_mutually_exclusive_group(required=True)
    src.add_argument("--scanner", metavar="FILE.toml", help="scanner description file")
    src.add_argument("--preset", choices=sorted(PRESETS), help="scanner preset")
    add.add_argument(
        "--separation", type=positive("mm"), metavar="MM", help="mirror separation (%(type)s; with --preset)"
    )
    add.add_argument(
        "--input-sigma",
        type=positive("scanner input units"),
        metavar="UNITS",
        help="input noise std (%(type)s): weights the pose covariance and tests the fit",
    )
    add.add_argument(
        "--max-residual",
        type=positive("mm"),
        default=None,
        metavar="MM",
        help="without --input-sigma: refuse a fit whose targets lie farther (rms) from their beams (%(type)s; "
        "default: 2 mm)",
    )
    add.add_argument(
        "--ldv-sign",
        type=int,
        choices=(1, -1),
        default=1,
        help="+1 (default) when the LDV reads motion toward the head as positive",
    )
    add.add_argument("--force", action="store_true", help="store the pose even when the fit is implausible")
    add.set_defaults(action_func=run_add_placement)
    add_import_parser(sub)

    rm = sub.add_parser(
        "remove-placement",
        help="remove a head placement, its pose and its measurements",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    rm.add_argument("campaign", metavar="RUN.sldv", help="campaign file")
    rm.add_argument("--id", required=True, dest="placement_id", metavar="ID", help="placement id, e.g. P1")
    rm.add_argument("--yes", action="store_true", help="remove without asking (needed when stdin is not a terminal)")
    rm.set_defaults(action_func=run_remove_placement)


def run(args) -> int:
    return args.action_func(args)


def run_new(args) -> int:
    from ..campaign import Campaign
    from ..geometry import read_geometry
    from ..progress import Progress, duration
    from ..workflow import grid_point_count, measurement_points
    from ._sizes import NEW_BYTES_PER_POINT, NEW_SECONDS_PER_POINT, check_points

    out = Path(args.campaign)
    if out.is_dir():
        raise InputError(f"{out}: is a directory; give the campaign file to create")
    if out.exists() and not args.overwrite:
        raise InputError(f"{out}: file exists; pass --overwrite to replace it")
    geo = read_geometry(args.geometry, units=args.units, node_frames=args.node_frames)
    say_notes("campaign", geo)  # no units declared, an implausible size, frames
    # counted before any work: a slip of --grid 0.01 would make millions of points
    if args.grid is not None:
        n_est, what = grid_point_count(geo.mesh, args.grid), f"--grid {args.grid:g} mm over {args.geometry}"
    elif args.points_from_nodes:
        n_est, what = geo.n_nodes, f"--points-from-nodes of {args.geometry}"
    else:
        n_est, what = 0, ""
    large = check_points(
        "campaign",
        n_est,
        what=what,
        max_points=args.max_points,
        yes=args.yes,
        seconds_per_point=NEW_SECONDS_PER_POINT,
        file_bytes_per_point=NEW_BYTES_PER_POINT,
    )
    shown = Progress(sys.stderr if large and not args.quiet else None)
    ids, pts, normals = measurement_points(
        geo,
        points_csv=args.points,
        from_nodes=args.points_from_nodes,
        grid_mm=args.grid,
        progress=lambda k, n: shown.count("grid: surface samples drawn", k, n),
    )
    if args.points_from_nodes and normals is not None:
        off = np.linalg.norm(normals, axis=1) == 0  # orphan nodes, or nodes of trace lines only
        if off.any():
            first = ", ".join(ids[i] for i in np.flatnonzero(off)[:5]) + (" ..." if off.sum() > 5 else "")
            if args.off_surface == "leave":
                keep = ~off
                ids, pts, normals = [i for i, k in zip(ids, keep) if k], pts[keep], normals[keep]
                note(
                    f"{int(off.sum())} of {len(off)} nodes are on no surface (first: {first}): left out; "
                    "--off-surface measure keeps them, without an incidence check"
                )
            else:
                note(
                    f"{int(off.sum())} of {len(off)} nodes are on no surface (first: {first}): kept, and aimed "
                    "at without an incidence check"
                )
            if not ids:
                raise InputError(f"{args.geometry}: none of its nodes is on a surface")
    source = (
        "the geometry's nodes"
        if args.points_from_nodes
        else f"a {args.grid:g} mm grid over the surface"
        if args.grid is not None
        else args.points
    )
    summary = geo.summary()
    shown.stage(f"  writing {len(ids)} points to {out} (about {duration(len(ids) * NEW_SECONDS_PER_POINT / 4)})")
    with Campaign.create(
        out,
        overwrite=args.overwrite,
        name=args.name or out.stem,
        geometry=geo,  # its mesh, node ids and lines: what `sldv export --uff` writes as the structure
        geometry_path=str(args.geometry),
        point_ids=ids,
        points=pts,
        normals=normals,
        meta={"geometry": summary, "points_from": str(source)},
    ):
        pass
    units = summary["units"] or "not given (numbers kept as mm)"
    print(f"created {out}: {len(ids)} measurement points from {source}")
    print(
        f"geometry: {args.geometry}: {summary['n_nodes']} nodes, {summary['n_triangles']} triangles, "
        f"{summary['n_lines']} lines; units {units}" + ("" if args.units is None else f", read as {args.units}")
    )
    print(
        "normals: from the nearest surface triangle"
        if normals is not None
        else "normals: none (the geometry has no surface: aiming cannot check incidence or visibility)"
    )
    return 0


def run_add_placement(args) -> int:
    from ..pose import Scanner, read_targets
    from ..workflow import MAX_RESIDUAL_MM, register_placement
    from ._campaign_files import open_campaign

    if args.separation is not None and args.scanner:
        raise InputError("--separation goes with --preset; a scanner file carries its own separation")
    scanner = (
        Scanner.from_preset(args.preset, separation_mm=args.separation) if args.preset else Scanner.load(args.scanner)
    )
    targets = read_targets(args.targets)
    max_res = MAX_RESIDUAL_MM if args.max_residual is None else args.max_residual
    with open_campaign(args.campaign) as camp:
        try:
            pid, res, verdict = register_placement(
                camp,
                scanner,
                targets,
                placement_id=args.placement_id,
                input_sigma=args.input_sigma,
                max_residual_mm=max_res,
                force=args.force,
                ldv_sign=args.ldv_sign,
                meta={"targets_file": str(args.targets)},
            )
        except ImplausiblePoseError as exc:  # show the fit that was refused, then the one-line error
            print(f"targets: {args.targets} ({len(targets)} targets)")
            print(exc.result.summary())
            raise
    print(f"targets: {args.targets} ({len(targets)} targets)")
    print(res.summary())
    if verdict:
        print(f"sldv campaign: warning: implausible fit stored because of --force: {verdict}", file=sys.stderr)
    print(f"stored placement {pid} in {args.campaign}")
    return 0


def _confirm(question: str) -> bool:
    """Ask ``question`` on the terminal; True only for y/yes (the default is no)."""
    print(f"{question} [y/N] ", end="", file=sys.stderr, flush=True)
    answer = sys.stdin.readline()
    return answer.strip().lower() in ("y", "yes")


def run_remove_placement(args) -> int:
    from ._campaign_files import open_campaign

    with open_campaign(args.campaign) as camp:
        pid = str(args.placement_id)
        if pid not in camp.placements:
            known = ", ".join(camp.placements) or "none"
            raise InputError(f"{args.campaign}: no placement {pid!r} (placements: {known}); nothing removed")
        camp.check_writable()  # read-only or locked: said before asking
        n = len(camp.measured_points(pid))
        fusion = camp.fusion()
        fused = fusion is not None and pid in fusion.placement_ids
        what = f"placement {pid}, its pose and its {n} measurement{'s' if n != 1 else ''}" + (
            " (and the stored fusion, which used it)" if fused else ""
        )
        if not args.yes:
            if not sys.stdin.isatty():
                raise InputError(
                    f"{args.campaign}: would remove {what}; stdin is not a terminal to ask: pass --yes to remove it"
                )
            if not _confirm(f"remove {what} from {args.campaign}?"):
                print(f"sldv campaign: nothing removed from {args.campaign}", file=sys.stderr)
                return 1
        done = camp.remove_placement(pid)
    print(
        f"removed placement {pid} and its {done['measurements']} measurements from {args.campaign}"
        + ("; the stored fusion used it and was removed: run `sldv fuse` again" if done["fusion_removed"] else "")
    )
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.campaign``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
