"""Run a simulated scanner/LDV controller: a Modbus TCP (or RTU serial) server on top of the simulated rig.

The mirrors move to each command in --settle seconds, the LDV returns the
line-of-sight velocity e . v plus noise at the current beam point, with a new
measurement (sequence counter + 1) every --measure-period seconds once settled.
Binds loopback by default; --port 0 picks a free port. The first line printed
is "listening on HOST:PORT".

--serial DEVICE [--baudrate N] serves Modbus RTU on that serial device
instead of TCP (same map, rig and faults; not with --host/--port, and no
--drop-after: a serial line has no connection to drop). The first line is
then "listening on DEVICE (RTU, N baud)".

--geometry FILE plays the rig on the user's structure (any file
`sldv geometry` reads, with surfaces): heads placed around it, targets and
measurement points on its nodes, vibrating in FE mode K of --modes FE.unv
(--mode K) or in the nodal ODS of --ods FILE.unv (dataset 55, e.g. a fused
ODS exported by sldv; --ods-frequency picks the line). --plan plan.json plays
the heads `sldv plan --format json` chose (--head K: its K-th, from 0) instead.
--rig-out DIR writes what a user needs to drive it and to judge the result:
targets.csv (name,x,y,z, for `sldv register-targets --targets`), scanner.toml
(for --scanner), truth.json (every head's pose, the frequency, the noise) and
truth_ods.uff (the ODS at the nodes, UFF 55, for `sldv correlate`). --operator
puts a simulated operator at the joystick, who holds the beam on each target
of targets.csv in turn for `sldv register-targets --interval S`. After the
"listening on" line the simulator says what it plays: the head and its pose,
the targets, the frequency, the LDV noise and the scanner.

Fault injection: --drop-after N (close each connection at its request N+1),
--delay S [--delay-every K], --exception CODE [--exception-every K]
[--exception-table TABLE], --freeze-counter, --force NAME=VALUE (e.g.
--force velocity_amplitude=nan).

Examples:
  sldv controller-sim --port 5020
  sldv controller-sim --port 0 --settle 0 --head 2 --word-order little
  sldv controller-sim --rig mini --drop-after 50 --delay 0.5 --delay-every 7
  sldv controller-sim --serial /dev/ttyUSB0 --baudrate 115200
  sldv controller-sim --port 0 --geometry model.unv --modes model.unv --mode 3
  sldv controller-sim --port 0 --geometry part.stl --units m --ods measured.uff --head 1
  sldv controller-sim --port 0 --geometry part.unv --ods ods.uff --plan plan.json --head 2 --rig-out rig --operator
"""

from __future__ import annotations

import asyncio
import sys

from ..exceptions import InputError
from ._options import add_node_frames, at_least, between, positive, say_notes

NAME = "controller-sim"
HELP = "simulated scanner/LDV controller (Modbus TCP or RTU server) on top of the simulated rig"
# arguments naming the files the command reads and writes: it refuses to write over what it reads
FILE_ROLES = (("map", "geometry", "modes", "ods", "plan"), ())
EXTRA, REQUIRES = "modbus", ("pymodbus",)
_HOST, _PORT, _BAUD = "127.0.0.1", 5020, 19200


def add_arguments(p) -> None:
    # defaults None, filled in by run(): an explicit --host/--port is an error with --serial
    p.add_argument("--host", help=f"address to bind (default: {_HOST}, loopback only)")
    p.add_argument(
        "--port", type=between(0, 65535, kind=int), help=f"TCP port (%(type)s; default: {_PORT}; 0 = pick a free one)"
    )
    p.add_argument(
        "--serial", metavar="DEVICE", help="serve Modbus RTU on this serial device instead of TCP (e.g. /dev/ttyUSB0)"
    )
    p.add_argument(
        "--baudrate",
        type=positive("bits/s", kind=int),
        metavar="N",
        help=f"serial line speed (%(type)s; default: {_BAUD})",
    )
    p.add_argument("--map", metavar="FILE.toml", help="register map (default: the built-in default map)")
    p.add_argument("--word-order", choices=("big", "little"), help="override the map's 32-bit word order")
    p.add_argument(
        "--rig",
        choices=("default", "mini"),
        help="simulated rig: default = SimulatedRig.default() (3 heads), mini = flat plate, 1 head",
    )
    g = p.add_argument_group("the rig on the user's structure")
    g.add_argument("--geometry", metavar="FILE", help="structure geometry (UFF/UNV, STL, OBJ, PLY, VTK)")
    g.add_argument("--units", choices=("mm", "m", "in"), help="units of the geometry file (overrides the file)")
    add_node_frames(g)
    g.add_argument("--modes", metavar="FE.unv", help="FE mode shapes (UFF 55/2414); with --mode")
    g.add_argument("--mode", type=at_least(0), metavar="K", help="the FE mode number to vibrate in (%(type)s)")
    g.add_argument("--ods", metavar="FILE.unv", help="or a nodal ODS (UFF 55) to vibrate in")
    g.add_argument(
        "--ods-frequency", type=positive("Hz"), metavar="HZ", help="the --ods line nearest this frequency (%(type)s)"
    )
    g.add_argument(
        "--plan", metavar="PLAN.json", help="play the heads of `sldv plan --format json` (--head K picks one, from 0)"
    )
    g.add_argument(
        "--rig-out",
        metavar="DIR",
        help="write targets.csv, scanner.toml, truth.json and truth_ods.uff there (the folder is made if missing)",
    )
    g.add_argument(
        "--operator",
        type=at_least(1),
        nargs="?",
        const=5,
        metavar="N",
        help="a simulated operator holds the beam on each target in turn, for N settled feedback reads "
        "(%(type)s; default 5, as `sldv register-targets --samples`; use its --interval S)",
    )
    p.add_argument(
        "--head", type=at_least(0), default=0, help="head placement of the rig to play (%(type)s; default: 0)"
    )
    p.add_argument(
        "--seed", type=at_least(0), default=0, help="seed of the rig and of the LDV noise (%(type)s; default: 0)"
    )
    p.add_argument(
        "--settle",
        type=at_least(0, "s", kind=float),
        default=0.02,
        metavar="S",
        help="mirror settle time (%(type)s; default 0.02)",
    )
    p.add_argument(
        "--measure-period",
        type=at_least(0, "s", kind=float),
        default=0.005,
        metavar="S",
        help="demodulation time per measurement (%(type)s; default 0.005; 0 = fresh on every read)",
    )
    p.add_argument(
        "--ldv-range",
        type=positive("mm/s/V"),
        default=100.0,
        metavar="MM_S_PER_V",
        help="LDV range (%(type)s; default: 100)",
    )
    p.add_argument(
        "--initial-counter",
        type=between(0, 0xFFFFFFFF, kind=int),
        default=0,
        help="first sequence counter value (%(type)s, the uint32 counter; default: 0)",
    )
    f = p.add_argument_group("fault injection")
    f.add_argument(
        "--drop-after", type=at_least(0), metavar="N", help="drop each connection after N requests (%(type)s)"
    )
    f.add_argument(
        "--delay",
        type=at_least(0, "s", kind=float),
        default=0.0,
        metavar="S",
        help="delay replies by S seconds (%(type)s)",
    )
    f.add_argument(
        "--delay-every", type=at_least(1), default=1, metavar="K", help="delay only every K-th request (%(type)s)"
    )
    f.add_argument(
        "--exception",
        type=between(1, 11, kind=int),
        metavar="CODE",
        help="answer with Modbus exception CODE (%(type)s: 1, 2, 3, 4, 5, 6, 7, 8, 10 or 11)",
    )
    f.add_argument(
        "--exception-every", type=at_least(1), default=1, metavar="K", help="... on every K-th request (%(type)s)"
    )
    f.add_argument(
        "--exception-table",
        choices=("holding", "input", "coil", "discrete"),
        help="... only for requests to this table",
    )
    f.add_argument("--freeze-counter", action="store_true", help="the sequence counter never advances")
    f.add_argument(
        "--force",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="force a quantity to VALUE on every read (repeatable; nan/inf allowed)",
    )


def _parse_force(items, rmap) -> dict:
    out = {}
    for item in items:
        name, sep, val = item.partition("=")
        if not sep:
            raise InputError(f"--force expects NAME=VALUE; got {item!r}")
        reg = rmap[name.strip()]
        if reg.is_bit:
            if val.strip().lower() not in ("0", "1", "true", "false"):
                raise InputError(f"--force {name}: a status bit takes 0/1/true/false; got {val!r}")
            out[reg.name] = val.strip().lower() in ("1", "true")
        else:
            try:
                out[reg.name] = float(val)
            except ValueError:
                raise InputError(f"--force {name}: not a number: {val!r}") from None
    return out


def geometry_rig(args):
    """SimulatedRig.from_geometry for --geometry with --modes/--mode or --ods."""
    import numpy as np

    from ..geometry import read_geometry, read_modes, read_ods
    from ..sim import SimulatedRig

    if args.rig is not None:
        raise InputError("--geometry replaces --rig: give one of them")
    if (args.modes is None) == (args.ods is None):
        raise InputError("--geometry needs either --modes FE.unv --mode K or --ods FILE")
    if args.modes is not None and args.mode is None:
        raise InputError("--modes needs --mode K (the mode number to vibrate in)")
    if args.ods is None and args.ods_frequency is not None:
        raise InputError("--ods-frequency goes with --ods")
    geometry = read_geometry(args.geometry, units=args.units, node_frames=args.node_frames)
    say_notes("controller-sim", geometry)  # no units declared, an implausible size, frames
    if geometry.mesh is None:
        raise InputError(f"{geometry.source} is a wireframe: the simulated rig needs surfaces for its beams to hit")
    heads, labels = None, None
    if getattr(args, "plan", None):
        from ._rig_out import read_plan

        planned = read_plan(args.plan, geometry)
        if args.head >= len(planned):
            raise InputError(f"--head {args.head}: {args.plan} has {len(planned)} heads (0..{len(planned) - 1})")
        labels, heads = [lab for lab, _ in planned], [pose for _, pose in planned]
    args.rig_context = (geometry, labels)  # for --rig-out and the summary
    if args.modes is not None:
        return SimulatedRig.from_geometry(
            geometry, modes=read_modes(args.modes), mode=args.mode, seed=args.seed, heads=heads
        )
    if args.mode is not None:
        raise InputError("--mode goes with --modes, not with --ods")
    ids, vals, freq = read_ods(args.ods, frequency_hz=args.ods_frequency)
    at = {int(i): k for k, i in enumerate(ids)}
    rows = np.array([at.get(int(n), -1) for n in geometry.node_ids])
    if (rows < 0).all():
        raise InputError(f"the ODS in {args.ods} shares no node id with the geometry {args.geometry}")
    ods = np.zeros((geometry.n_nodes, 3), dtype=complex)  # nodes the ODS does not give stand still
    ods[rows >= 0] = vals[rows[rows >= 0]]
    return SimulatedRig.from_geometry(
        geometry, ods=ods, frequency_hz=freq if freq > 0 else None, seed=args.seed, heads=heads
    )


def _check_options(args) -> None:
    """Range-check the numeric options, naming the option (the simulator checks them again, by parameter)."""
    import math

    from ..modbus.server import EXCEPTION_CODES

    for opt, value in (
        ("--settle", args.settle),
        ("--measure-period", args.measure_period),
        ("--delay", args.delay),
        ("--ldv-range", args.ldv_range),
    ):
        if not math.isfinite(value) or value < 0:
            raise InputError(f"{opt} must be a finite number >= 0; got {value:g}")
    for opt, value, low in (
        ("--delay-every", args.delay_every, 1),
        ("--exception-every", args.exception_every, 1),
        ("--drop-after", args.drop_after, 0),
        ("--seed", args.seed, 0),
        ("--head", args.head, 0),
        ("--initial-counter", args.initial_counter, 0),
    ):
        if value is not None and value < low:
            raise InputError(f"{opt} must be an integer >= {low}; got {value}")
    if args.initial_counter > 0xFFFFFFFF:
        raise InputError(f"--initial-counter must fit the uint32 counter (0..4294967295); got {args.initial_counter}")
    if args.exception is not None and args.exception not in EXCEPTION_CODES:
        raise InputError(
            f"--exception must be a Modbus exception code ({', '.join(map(str, EXCEPTION_CODES))}); "
            f"got {args.exception}"
        )


def build(args):
    """The ControllerSimulator the arguments describe (not started)."""
    from ..modbus.regmap import RegisterMap
    from ..modbus.server import (
        ControllerSimulator,
        Faults,
        SimulatorOptions,
    )  # here: `sldv --help` starts without pymodbus

    _check_options(args)
    rmap = RegisterMap.load(args.map) if args.map else RegisterMap.default()
    if args.word_order:
        rmap = rmap.with_word_order(args.word_order)
    rehearsal = ("plan", "rig_out", "operator")
    if getattr(args, "geometry", None):
        rig = geometry_rig(args)
    elif any(getattr(args, k, None) is not None for k in ("modes", "mode", "ods", "units", "ods_frequency")):
        raise InputError("--modes, --mode, --ods, --ods-frequency and --units go with --geometry FILE")
    elif any(getattr(args, k, None) is not None for k in rehearsal):
        raise InputError("--plan, --rig-out and --operator go with --geometry FILE (the rig on your structure)")
    elif args.rig == "mini":
        from ..modbus._minirig import MiniRig

        rig = MiniRig(seed=args.seed)
    else:
        from ..sim import SimulatedRig

        rig = SimulatedRig.default(seed=args.seed)
    faults = Faults(
        drop_after=args.drop_after,
        delay_s=args.delay,
        delay_every=args.delay_every,
        exception_code=args.exception,
        exception_every=args.exception_every,
        exception_table=args.exception_table,
        freeze_counter=args.freeze_counter,
        force=_parse_force(args.force, rmap),
    )
    sim = ControllerSimulator(
        rig,
        head=args.head,
        register_map=rmap,
        faults=faults,
        options=SimulatorOptions(
            settle_time_s=args.settle,
            measure_period_s=args.measure_period,
            ldv_range=args.ldv_range,
            initial_counter=args.initial_counter,
            seed=args.seed,
        ),
    )
    if getattr(args, "operator", None) is not None:
        import numpy as np

        # the operator's aim on each target: the true inputs plus the rig's input noise, seeded per head
        ts = rig.register(args.head, rng=np.random.default_rng([args.seed, args.head]))
        if ts.names != list(rig.targets.names):
            hidden = sorted(set(rig.targets.names) - set(ts.names))
            raise InputError(f"head {args.head} does not see the targets {', '.join(hidden)}")
        sim.operate(ts.inputs, samples=args.operator)
    return sim


def _rehearsal(args, rig) -> list[str]:
    """Write --rig-out (when given) and say what the simulator plays."""
    from ._rig_out import check_outputs, describe, write_rig

    geometry, labels = args.rig_context
    labels = labels or [f"P{k + 1}" for k in range(len(rig.heads))]
    paths = None
    if args.rig_out:
        inputs = [(opt, getattr(args, opt.replace("-", "_"))) for opt in ("geometry", "modes", "ods", "plan", "map")]
        folder = check_outputs(args.rig_out, inputs)
        sources = {"geometry": args.geometry, "plan": args.plan}
        paths = write_rig(
            folder, rig, head=args.head, labels=labels, geometry=geometry, seed=args.seed, sources=sources
        )
    return describe(rig, head=args.head, labels=labels, plan=args.plan, paths=paths, operator=args.operator)


def run(args) -> int:
    serial = getattr(args, "serial", None)
    if serial:
        if args.host is not None or args.port is not None:
            raise InputError("--serial replaces TCP: give either --serial DEVICE or --host/--port, not both")
        if args.drop_after is not None:
            raise InputError(
                "--drop-after needs a TCP connection; a serial line has none to drop "
                "(use --delay beyond the client's timeout for lost replies)"
            )
        baudrate = _BAUD if args.baudrate is None else args.baudrate
        if baudrate <= 0:
            raise InputError(f"--baudrate must be a positive number of bits/s; got {baudrate}")
    elif getattr(args, "baudrate", None) is not None:
        raise InputError("--baudrate applies to --serial DEVICE only")
    host = _HOST if args.host is None else args.host
    port = _PORT if args.port is None else args.port
    if not serial and not 0 <= port <= 65535:
        raise InputError(f"--port must be 0..65535; got {port}")
    if getattr(args, "operator", None) is not None and args.operator < 1:
        raise InputError(f"--operator must be an integer >= 1 (settled reads per target); got {args.operator}")
    sim = build(args)
    said = _rehearsal(args, sim.rig) if getattr(args, "geometry", None) else []

    def ready(port):
        print(f"listening on {host}:{port}", flush=True)
        for line in said:
            print(line, flush=True)
        if host not in ("127.0.0.1", "localhost", "::1"):
            print(
                f"sldv controller-sim: warning: bound to {host}, reachable from the network",
                file=sys.stderr,
                flush=True,
            )

    def ready_serial(device):
        print(f"listening on {device} (RTU, {baudrate} baud)", flush=True)
        for line in said:
            print(line, flush=True)

    try:
        if serial:
            asyncio.run(sim.serve_serial(serial, baudrate=baudrate, ready=ready_serial))
        else:
            asyncio.run(sim.serve(host, port, ready=ready))
    except KeyboardInterrupt:
        pass
    return 0


def main(argv=None) -> int:
    """Run this subcommand alone: ``python -m sldv_core.cli.controller_sim``."""
    from ._standalone import standalone

    return standalone(sys.modules[__name__], argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
