"""Optional renderers found through entry points, so that sldv_core never imports them.

A package that draws pictures (the PyVista plugin ``sldv_pyvista``) declares
itself in its packaging metadata::

    [options.entry_points]
    sldv.renderers =
        pyvista = sldv_pyvista.render:render_ods

and :func:`load_renderer` finds it at run time. The dependency points one way:
the plugin imports sldv_core, sldv_core only reads installed metadata.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import metadata

__all__ = ["RENDERER_GROUP", "COMMAND_GROUP", "load_renderer", "renderer_names", "command_entry_points"]

#: Entry-point group of the ODS renderers.
RENDERER_GROUP = "sldv.renderers"
#: Entry-point group of plugin subcommands: each value is a module with NAME, HELP, add_arguments, run.
COMMAND_GROUP = "sldv.commands"


def _entry_points(group: str) -> list:
    # Looked up on the module at call time (not bound at import) so one test can substitute the list.
    return list(metadata.entry_points(group=group))


def renderer_names(*, group: str = RENDERER_GROUP) -> list[str]:
    """List the names of the installed renderers.

    Parameters
    ----------
    group : str
        Entry-point group to look in (:data:`RENDERER_GROUP`).

    Returns
    -------
    list of str
        The entry-point names, sorted, each once.

    Examples
    --------
    >>> isinstance(renderer_names(), list)
    True
    """
    return sorted({ep.name for ep in _entry_points(group)})


def load_renderer(name: str = "pyvista", *, group: str = RENDERER_GROUP) -> Callable | None:
    """The renderer registered under ``name``, or None when none is installed.

    Parameters
    ----------
    name : str
        Entry-point name in ``group`` (``"pyvista"``: :func:`sldv_pyvista.render_ods`).
    group : str
        Entry-point group, :data:`RENDERER_GROUP` by default.

    Returns
    -------
    callable or None
        None when no installed distribution declares ``name``, or when the
        one that does cannot be imported (its own optional dependency, e.g.
        pyvista, is missing: as good as not installed). Errors other than
        ImportError raised while importing the plugin propagate.

    Examples
    --------
    >>> load_renderer("no-such-renderer") is None
    True
    """
    matches = [ep for ep in _entry_points(group) if ep.name == name]
    # Several matches happen with the same distribution seen twice on sys.path (editable + build):
    # the first is the one importlib would import anyway.
    for ep in matches:
        try:
            return ep.load()
        except ImportError:
            continue
    return None


def command_entry_points(*, group: str = COMMAND_GROUP) -> dict:
    """Find the plugin subcommands declared by installed packages.

    Parameters
    ----------
    group : str
        Entry-point group to look in (:data:`COMMAND_GROUP`).

    Returns
    -------
    dict
        ``{name: importlib.metadata.EntryPoint}``, the first entry point of each name.

    Examples
    --------
    >>> isinstance(command_entry_points(group="no.such.group"), dict)
    True
    """
    out: dict = {}
    for ep in _entry_points(group):
        out.setdefault(ep.name, ep)
    return out
