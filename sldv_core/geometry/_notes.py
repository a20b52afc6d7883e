"""What a geometry reader noticed about a file, as a kind that callers test and a text that users read."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from .. import validation as v

__all__ = ["GeometryNote"]


@dataclass(frozen=True)
class GeometryNote:
    """One note of :attr:`Geometry.notes <sldv_core.geometry.Geometry.notes>`: its kind and its text.

    Callers decide by :attr:`kind` (an implausible size may explain an error that follows, the others
    are for the record); the :attr:`text` is what users read, unchanged by the kind.

    Parameters
    ----------
    kind : {"no-units", "implausible-size", "node-frames", "result-frames", "skipped-elements", "other"}
        ``"no-units"``: the file declares no units and its numbers were read as mm.
        ``"implausible-size"``: the structure is too small or too large for a vibrometer test
        (most likely wrong units; see :func:`~sldv_core.geometry.size_notes`).
        ``"node-frames"``: a UFF dataset 2411 names export coordinate systems that are not the part
        system. ``"result-frames"``: result vectors at nodes that the file does not define were read as
        global although the file defines other coordinate systems. ``"skipped-elements"``: elements
        of an unsupported type were left out.
        ``"other"``: free text given by a caller.
    text : str
        The note as users read it, one line.

    Examples
    --------
    >>> n = GeometryNote("no-units", "the file declares no units")
    >>> n.kind, str(n)
    ('no-units', 'the file declares no units')
    >>> GeometryNote("units", "?")
    Traceback (most recent call last):
    ...
    sldv_core.exceptions.InputError: unknown note kind 'units'; choose one of no-units, ...
    """

    #: The kinds of note, in no particular order.
    KINDS: ClassVar[tuple[str, ...]] = (
        "no-units",
        "implausible-size",
        "node-frames",
        "result-frames",
        "skipped-elements",
        "other",
    )

    kind: str
    text: str

    def __post_init__(self) -> None:
        v.choice(self.kind, "note kind", self.KINDS)
        object.__setattr__(self, "text", str(self.text))

    def __str__(self) -> str:
        return self.text
