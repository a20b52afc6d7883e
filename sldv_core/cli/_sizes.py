"""How big a job is, said before it starts: its point count, its file and the time it will take.

``sldv campaign new`` (``--grid``, ``--points-from-nodes``) and ``sldv plan`` count the measurement
points before any work. More than ``--max-points`` (default :data:`LARGE_POINTS`) is refused unless
``--yes``, with one line that gives the count, the file size and the time to expect; with ``--yes``
the same line is a warning and the work shows its progress (``--quiet``: none). A campaign of
5 million points made by a slip of ``--grid 0.01`` was a 290 MB file made without a word.
"""

from __future__ import annotations

import sys

from ..exceptions import InputError
from ..progress import duration
from ._options import positive

__all__ = [
    "LARGE_POINTS",
    "NEW_BYTES_PER_POINT",
    "NEW_SECONDS_PER_POINT",
    "PLAN_SECONDS_PER_POINT",
    "PLAN_BYTES_PER_POINT",
    "PLAN_FIXED_SECONDS",
    "check_points",
    "add_size_arguments",
]

#: More measurement points than this need --yes (a large modal test has a few thousand).
LARGE_POINTS = 200_000
#: Bytes of a new campaign file per point (ids, coordinates, normals): 58-61 measured at 0.25-1 M points.
NEW_BYTES_PER_POINT = 60
#: Seconds per point of `campaign new --grid` (sampling and writing): 72-150 us measured on the 2-core
#: test machine ; the larger, so that the time said is not too short.
NEW_SECONDS_PER_POINT = 1.5e-4
#: Seconds per point of `sldv plan` (visibility rays and the search): 2 million points took over 90 s.
PLAN_SECONDS_PER_POINT = 4.5e-5
#: Seconds of `sldv plan` whatever the points (candidates, the search's starts): 96 points took 10 s.
PLAN_FIXED_SECONDS = 10.0
#: Bytes of memory per point of `sldv plan`: 2 million points took 4 GB.
PLAN_BYTES_PER_POINT = 2000


def _size(n_bytes: float) -> str:
    if n_bytes >= 1e9:
        return f"{n_bytes / 1e9:.1f} GB"
    return f"{n_bytes / 1e6:.0f} MB" if n_bytes >= 1e6 else f"{max(n_bytes / 1e3, 1):.0f} kB"


def check_points(
    command: str,
    n: int,
    *,
    what: str,
    max_points: int,
    yes: bool,
    seconds_per_point: float,
    file_bytes_per_point: float | None = None,
    memory_bytes_per_point: float | None = None,
    fixed_seconds: float = 0.0,
) -> bool:
    """Refuse (InputError) or warn of more than ``max_points`` points; True when the job is large.

    ``what`` says where the points come from (``"--grid 0.01 mm"``). The line gives the count,
    the file (or memory) it takes and the time it will take.
    """
    if n <= max_points:
        return False
    parts = []
    if file_bytes_per_point is not None:
        parts.append(f"a file of about {_size(n * file_bytes_per_point)}")
    if memory_bytes_per_point is not None:
        parts.append(f"about {_size(n * memory_bytes_per_point)} of memory")
    parts.append(f"about {duration(fixed_seconds + n * seconds_per_point)}")
    text = f"{what}: about {n} measurement points, more than --max-points {max_points}: {', '.join(parts)}"
    if not yes:
        raise InputError(f"{text}; pass --yes to go on (or --max-points N), or ask for fewer points")
    print(f"sldv {command}: warning: {text}", file=sys.stderr, flush=True)
    return True


def add_size_arguments(p, verb: str) -> None:
    """``--max-points``, ``--yes`` and ``--quiet``: the size check of :mod:`sldv_core.cli._sizes`."""
    p.add_argument(
        "--max-points",
        type=positive(kind=int),
        default=LARGE_POINTS,
        metavar="N",
        help=f"more measurement points than this are refused unless --yes (%(type)s; default: {LARGE_POINTS})",
    )
    p.add_argument(
        "--yes", action="store_true", help=f"{verb} more than --max-points points (warned of, with progress)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
