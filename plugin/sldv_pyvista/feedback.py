"""Mirror feedback of the Modbus controller as a registration input source.

``plotter.sldv.register(scanner, inputs=MirrorFeedback(controller))``: each
click records the mirror feedback the controller reports at that moment. The
controller (``sldv_core.modbus.ScannerController``, needs the ``modbus``
extra) is what the user aims the laser with; ``sldv controller-sim`` plays
one with no hardware.
"""

from __future__ import annotations

from sldv_core import InputError

__all__ = ["MirrorFeedback", "parse_address", "connect_controller"]


def parse_address(text: str, *, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``HOST:PORT`` (or ``PORT``) as ``(host, port)``.

    Examples
    --------
    >>> parse_address("127.0.0.1:5020"), parse_address("5021")
    (('127.0.0.1', 5020), ('127.0.0.1', 5021))
    """
    host, _, port = str(text).rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise InputError(f"controller address must be HOST:PORT; got {text!r}") from None
    if not 0 < number < 65536:
        raise InputError(f"controller port must be 1..65535; got {number}")
    return (host or default_host), number


def connect_controller(address: str, *, timeout_s: float = 1.0):
    """A connected ``ScannerController`` at ``HOST:PORT`` (``ControllerConnectionError`` when nobody answers)."""
    from sldv_core.modbus import ControllerOptions, ScannerController

    host, port = parse_address(address)
    return ScannerController(host, port, options=ControllerOptions(timeout_s=timeout_s, retries=1)).connect()


class MirrorFeedback:
    """Callable: the controller's current mirror feedback ``(x, y)`` in volts.

    Errors of the link (``ControllerTimeout``, ``ControllerConnectionError``)
    propagate as they are: the registration writes them in its status line
    and records nothing.
    """

    def __init__(self, controller):
        self.controller = controller
        self.reads = 0

    def __call__(self) -> tuple[float, float]:
        snap = self.controller.read(["mirror_x_feedback", "mirror_y_feedback"])
        self.reads += 1
        return float(snap["mirror_x_feedback"]), float(snap["mirror_y_feedback"])
