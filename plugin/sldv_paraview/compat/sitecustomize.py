"""Let Debian's ParaView 5.11 load decorator-based Python plugins under Python 3.11.

ParaView 5.11's ``paraview/detail/pythonalgorithm.py`` does ``from inspect import
getargspec``, a function Python 3.11 removed, so every ``paraview.util.vtkAlgorithm``
plugin fails to load ("cannot import name 'getargspec' from 'inspect'") before any
plugin code runs. Python imports ``sitecustomize`` at start-up in pvpython, pvbatch
and the GUI alike, so putting this folder first on ``PYTHONPATH`` restores the name
before ParaView needs it::

    PYTHONPATH=/path/to/sldv/plugin/sldv_paraview/compat pvpython script.py

ParaView 5.12+ no longer uses ``getargspec``, and Pythons that still have it keep
theirs: there this file only hands over to the next ``sitecustomize``.

Because a ``sitecustomize`` on ``PYTHONPATH`` hides the system's own (Debian's
installs the apport hook), this one then runs the next ``sitecustomize`` found
further along ``sys.path``, so nothing the system set up is lost.
"""

import collections
import inspect
import os
import sys

if not hasattr(inspect, "getargspec"):
    ArgSpec = collections.namedtuple("ArgSpec", "args varargs keywords defaults")

    def getargspec(func):
        """The Python < 3.11 ``inspect.getargspec``, from ``getfullargspec`` (keyword-only args ignored)."""
        spec = inspect.getfullargspec(func)
        return ArgSpec(spec.args, spec.varargs, spec.varkw, spec.defaults)

    inspect.getargspec = getargspec


def _run_next_sitecustomize() -> None:
    """Execute the ``sitecustomize.py`` this one shadows, if there is one."""
    here = os.path.dirname(os.path.abspath(__file__))
    for entry in sys.path:
        folder = os.path.abspath(entry or os.getcwd())
        candidate = os.path.join(folder, "sitecustomize.py")
        if folder == here or not os.path.isfile(candidate):
            continue
        with open(candidate, "rb") as handle:
            code = compile(handle.read(), candidate, "exec")
        exec(code, {"__name__": "sitecustomize", "__file__": candidate})
        return


_run_next_sitecustomize()
