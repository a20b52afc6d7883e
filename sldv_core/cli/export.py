"""Export the campaign's stored fused ODS (run `sldv fuse` first) to UFF or CSV.

--uff FILE writes the units (dataset 164: mm), the structure the campaign
keeps (nodes 2411, surface triangles 2412, trace lines 82) with the
measurement points as nodes, the fused ODS (one dataset 55 per frequency
line, part frame) and, unless --no-spectra, every measured line-of-sight
spectrum (dataset 58) along its beam (a node and coordinate system 2420 of
its own, +Z the beam); needs pyuff. See docs/geometry.md, "The UFF export". --csv FILE writes one row
per point and line: point_id,x_mm,y_mm,z_mm,frequency_hz,vx_re,vx_im,vy_re,
vy_im,vz_re,vz_im,sx_re,sy_re,sz_re,condition,n_heads,fused (empty velocity
where a point was not fused). Both files are written atomically and piece
by piece, so a big result (10 000 points x 1600 lines) needs little more
memory than the fused result itself; progress goes to stderr (--quiet: none).

Examples:
  sldv export run.sldv --uff run.uff
  sldv export run.sldv --csv ods.csv
  sldv export run.sldv --uff ods_only.uff --no-spectra
"""

from __future__ import annotations

import sys

NAME = "export"
HELP = "export the stored fused ODS to UFF (structure, units, ODS, spectra) or CSV"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("campaign",), ("uff", "csv"))


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="RUN.sldv", help="campaign file (fused with `sldv fuse`)")
    dest = p.add_mutually_exclusive_group(required=True)
    dest.add_argument("--uff", metavar="FILE", help="UFF file to write")
    dest.add_argument("--csv", metavar="FILE", help="CSV file to write")
    p.add_argument(
        "--no-spectra", dest="spectra", action="store_false", help="UFF: leave out the measured spectra (dataset 58)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args) -> int:
    from ..atomic import atomic_file
    from ..campaign import campaign_result, iter_ods_csv, load_fusion, ods_at_campaign_points, uff_note
    from ..progress import Progress
    from ..validation import output_file
    from ._campaign_files import open_campaign

    target = output_file(args.uff or args.csv, "UFF file" if args.uff else "CSV file")  # before the work
    shown = Progress(None if args.quiet else sys.stderr)
    with open_campaign(args.campaign, readonly=True) as camp:
        if camp.fusion() is None:
            load_fusion(camp)  # the error that says to run sldv fuse first
        fusion = campaign_result(camp)  # the stored fusion, with its notes (also in the CSV's header)
        for note in fusion.notes:  # exported all the same: it is what the file holds
            print(f"sldv export: note: {note}", file=sys.stderr)
        if args.csv:
            # Written piece by piece: the text of a big result (5 GB at 10 000 points x 1600 lines) is
            # never held whole.
            with atomic_file(target) as tmp, open(tmp, "w", encoding="utf-8", newline="\n") as out:
                for piece in iter_ods_csv(camp, fusion, progress=lambda k, n: shown.count("points written", k, n)):
                    out.write(piece)
            n_lines = len(fusion.frequency_hz)
            print(
                f"wrote {target}: {len(camp.point_ids)} points x {n_lines} line{'s' if n_lines != 1 else ''} "
                f"({int(fusion.fused.sum())} fused)"
            )
            return 0
        from ..geometry import export_uff

        if camp.geometry is None:  # an assumption the export rests on: said here and in the file
            print(
                "sldv export: note: "
                + (
                    "the campaign keeps its mesh but no node ids (made before sldv stored them): mesh nodes "
                    "at no measurement point are numbered after the points"
                    if camp.mesh is not None
                    else "the campaign keeps no structure: the UFF file has the measurement points only"
                ),
                file=sys.stderr,
            )
        counts = export_uff(
            target,
            camp,
            ods=ods_at_campaign_points(camp, fusion),
            ods_frequency_hz=fusion.frequency_hz,
            spectra=args.spectra,
            progress=lambda k, n: shown.count("datasets written", k, n),
            ods_note=uff_note(fusion),
        )
    print(f"wrote {target}: datasets " + ", ".join(f"{k}: {n}" for k, n in counts.items()))
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.export``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
