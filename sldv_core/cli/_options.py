"""Options that several commands share, defined once (their names, choices and help)."""

from __future__ import annotations

from ..geometry import NODE_FRAMES

__all__ = ["add_node_frames"]


def add_node_frames(parser) -> None:
    """``--node-frames part|export``: how UFF node coordinates are read (:func:`sldv_core.read_geometry`)."""
    parser.add_argument(
        "--node-frames",
        choices=NODE_FRAMES,
        default="part",
        help="UFF node coordinates: part (the default: 2411 as written, in the part system; 15 through its "
        "definition system) or export (2411 through each node's export system, as some tools write them)",
    )
