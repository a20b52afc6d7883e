"""Print the state of a campaign file: geometry, points, placements, measurements, the fused result.

Examples:
  sldv info run.sldv
  sldv info run.sldv --format json
"""

from __future__ import annotations

import json
import sys

NAME = "info"
HELP = "print the state of a campaign file: points, placements and their poses, measurements, fusion"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("campaign",), ())


def add_arguments(p) -> None:
    p.add_argument("campaign", metavar="RUN.sldv", help="campaign file")
    p.add_argument("--format", choices=("text", "json"), default="text", help="output format")


def campaign_state(camp) -> dict:
    """The facts ``sldv info`` prints, as a JSON-ready dict."""
    placements = []
    for pid, pl in camp.placements.items():
        d = pl.diagnostics or {}
        placements.append(
            {
                "id": pid,
                "scanner": pl.scanner.preset,
                "registered": pl.pose is not None,
                "targets": None if pl.targets is None else len(pl.targets),
                "rms_residual_input": d.get("rms_residual_input"),
                "translation_mm": None if pl.pose is None else [float(x) for x in pl.pose.translation],
                "ldv_sign": pl.ldv_sign,
                "measured": len(camp.measured_points(pid)),
                "forced": bool((pl.meta or {}).get("forced_despite")),
            }
        )
    f = camp.fusion() if hasattr(camp, "fusion") else None
    fusion = None
    if f is not None:
        fused = f.point_arrays.get("fused")
        from ..campaign import stale_fusion

        fusion = {
            "placements": list(f.placement_ids),
            "n_points": len(f.point_ids),
            "n_fused": None if fused is None else int(fused.sum()),
            "n_lines": int(len(f.frequency_hz)),
            "frequency_hz": [float(f.frequency_hz[0]), float(f.frequency_hz[-1])],
            "out_of_date": stale_fusion(camp, stored=f) or None,
        }
    n_meas = getattr(camp, "n_measurements", None)
    return {
        "name": camp.name,
        "geometry_path": camp.geometry_path,
        "n_triangles": 0 if camp.mesh is None else int(camp.mesh.n_faces),
        "n_points": len(camp.point_ids),
        "normals": camp.normals is not None,
        "placements": placements,
        "n_measurements": len(camp.measurements) if n_meas is None else int(n_meas),
        "fusion": fusion,
    }


def run(args) -> int:
    from ._campaign_files import open_campaign

    with open_campaign(args.campaign, readonly=True) as camp:
        st = campaign_state(camp)
    if args.format == "json":
        print(json.dumps(st, indent=2))
        return 0
    print(f"campaign: {args.campaign} ({st['name'] or 'unnamed'})")
    print(f"geometry: {st['geometry_path'] or 'none'}; mesh of {st['n_triangles']} triangles")
    print(f"measurement points: {st['n_points']} ({'with' if st['normals'] else 'without'} normals)")
    print(f"placements: {len(st['placements'])}; measurements: {st['n_measurements']}")
    for p in st["placements"]:
        pose = (
            "not registered"
            if not p["registered"]
            else "T = ("
            + ", ".join(f"{x:.1f}" for x in p["translation_mm"])
            + ") mm"
            + (f", rms residual {p['rms_residual_input']:.3g}" if p["rms_residual_input"] is not None else "")
            + (" (forced despite an implausible fit)" if p["forced"] else "")
        )
        print(f"  {p['id']}: {p['scanner']}, LDV sign {p['ldv_sign']:+d}, {pose}; {p['measured']} points measured")
    f = st["fusion"]
    if f is None:
        print("fused ODS: none (run `sldv fuse`)")
    else:
        band = (
            f"{f['frequency_hz'][0]:g} Hz"
            if f["n_lines"] == 1
            else f"{f['n_lines']} lines, {f['frequency_hz'][0]:g}-{f['frequency_hz'][1]:g} Hz"
        )
        print(f"fused ODS: {f['n_fused']} of {f['n_points']} points from {', '.join(f['placements'])}; {band}")
        if f["out_of_date"]:
            print(f"note: {f['out_of_date']}")
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.info``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
