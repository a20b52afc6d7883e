"""Read a structure geometry file and print what was found: nodes, triangles, lines, units, bounds.

UFF/UNV (datasets 15/2411 nodes, 2412 elements, 82 trace lines, 164 units;
needs pyuff) and STL, OBJ, PLY, VTK, VTP, VTU (needs VTK). Coordinates are
converted to mm with the units the file declares (UFF 164) or --units; a file
that declares none keeps its numbers and says "units not given".

--format json prints exactly {"n_nodes", "n_triangles", "n_lines",
"bounds_mm": [[x, y, z], [x, y, z]], "units": "mm" | "m" | "in" | null,
"node_id_range": [first, last]}, with "units" as declared by the file.

Examples:
  sldv geometry model.unv
  sldv geometry testlab_wireframe.uff --format json
  sldv geometry plate.stl --units m
"""

from __future__ import annotations

import json
import sys

from ..geometry import UNIT_TO_MM, read_geometry
from ._options import add_node_frames

NAME = "geometry"
HELP = "read a structure geometry file (UFF/UNV, STL, OBJ, PLY, VTK) and print its counts, units and bounds"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("file",), ())


def add_arguments(p) -> None:
    p.add_argument("file", metavar="FILE", help="geometry file (.uff/.unv, .stl, .obj, .ply, .vtk, .vtp, .vtu)")
    p.add_argument("--units", choices=tuple(UNIT_TO_MM), help="units of the file's numbers (overrides the file)")
    add_node_frames(p)
    p.add_argument("--format", choices=("text", "json"), default="text", help="output format (default: text)")


def run(args) -> int:
    geom = read_geometry(args.file, units=args.units, node_frames=args.node_frames)
    if args.format == "json":
        json.dump(geom.summary(), sys.stdout)
        sys.stdout.write("\n")
    else:
        print(geom.describe())
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.geometry``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
