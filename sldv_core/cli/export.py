"""Export the campaign's stored fused ODS (run `sldv fuse` first) to UFF or CSV.

--uff FILE writes the measurement points (dataset 15), the fused ODS (one
dataset 55 per frequency line) and, unless --no-spectra, every measured
line-of-sight spectrum (dataset 58); needs pyuff. --csv FILE writes one row
per point and line: point_id,x_mm,y_mm,z_mm,frequency_hz,vx_re,vx_im,vy_re,
vy_im,vz_re,vz_im,sx_re,sy_re,sz_re,condition,n_heads,fused (empty velocity
where a point was not fused). Both files are written atomically.

Examples:
  sldv export run.sldv --uff run.uff
  sldv export run.sldv --csv ods.csv
  sldv export run.sldv --uff ods_only.uff --no-spectra
"""

from __future__ import annotations

import sys

NAME = "export"
HELP = "export the stored fused ODS to UFF (datasets 15, 55, 58) or CSV"


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="RUN.sldv", help="campaign file (fused with `sldv fuse`)")
    dest = p.add_mutually_exclusive_group(required=True)
    dest.add_argument("--uff", metavar="FILE", help="UFF file to write")
    dest.add_argument("--csv", metavar="FILE", help="CSV file to write")
    p.add_argument("--no-spectra", dest="spectra", action="store_false",
                   help="UFF: leave out the measured spectra (dataset 58)")


def run(args) -> int:
    from .._atomic import atomic_write_text
    from ..campaign_fusion import load_fusion, ods_at_campaign_points, ods_csv
    from ..validation import output_file
    from ._campaign_files import open_campaign

    target = output_file(args.uff or args.csv, "UFF file" if args.uff else "CSV file")  # before the work
    with open_campaign(args.campaign, readonly=True) as camp:
        fusion = load_fusion(camp)
        if args.csv:
            atomic_write_text(target, ods_csv(camp, fusion))
            n_lines = len(fusion.frequency_hz)
            print(f"wrote {target}: {len(camp.point_ids)} points x {n_lines} line{'s' if n_lines != 1 else ''} "
                  f"({int(fusion.fused.sum())} fused)")
            return 0
        from ..uff import export_uff

        counts = export_uff(target, camp, ods=ods_at_campaign_points(camp, fusion),
                            ods_frequency_hz=fusion.frequency_hz, spectra=args.spectra)
    print(f"wrote {target}: datasets 15: {counts[15]}, 55: {counts[55]}, 58: {counts[58]}")
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.export``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
