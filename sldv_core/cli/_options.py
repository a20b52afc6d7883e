"""Options that several commands share, defined once (their names, choices and help)."""

from __future__ import annotations

from ..geometry import NODE_FRAMES
from . import note  # the command line's notes (its __init__ has run before any command module loads)

__all__ = ["add_node_frames", "say_notes"]


def add_node_frames(parser) -> None:
    """``--node-frames part|export``: how UFF node coordinates are read (:func:`sldv_core.read_geometry`)."""
    parser.add_argument(
        "--node-frames",
        choices=NODE_FRAMES,
        default="part",
        help="UFF node coordinates: part (the default: 2411 as written, in the part system; 15 through its "
        "definition system) or export (2411 through each node's export system, as some tools write them)",
    )


def say_notes(command: str, geometry) -> None:
    """The notes of a geometry (no units declared, an implausible size, its frames), through :func:`note`.

    An implausible size (most likely wrong units) also joins an error's line: it may be its cause.
    """
    for n in geometry.notes:
        note(n.text, with_errors=n.kind == "implausible-size")
