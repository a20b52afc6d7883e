"""The package layout: the public names, the layers between subpackages, and imports only at the top.

sldv_core is grouped by domain (docs/architecture.md). These tests hold the layout to what it claims:
each subpackage imports only those below it (no cycle), nothing is imported inside a function except
in the command line (which loads each command lazily so that it starts fast), and the names that
``sldv_core`` exports change only by a deliberate, listed decision.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

import sldv_core

PKG = Path(sldv_core.__file__).parent

#: Each group may import the groups listed (and itself). Base modules import only base modules.
BASE = {"exceptions", "validation", "atomic", "optional", "plugins", "version", "progress"}
MAY_IMPORT = {
    "base": set(),
    "pose": {"base"},
    "geometry": {"base"},
    "spectra": {"base"},
    "aiming": {"base", "pose", "geometry"},
    "fusion": {"base", "pose"},
    "sim": {"base", "pose", "geometry"},
    "planning": {"base", "pose", "geometry"},
    "campaign": {"base", "pose", "geometry", "fusion", "spectra"},
    "modbus": {"base", "pose", "sim"},
    "workflow": {"base", "pose", "geometry", "aiming", "fusion", "spectra", "campaign"},
    "demo": {"base", "pose", "geometry", "aiming", "fusion", "spectra", "sim", "campaign", "workflow"},
    "cli": {
        "base",
        "pose",
        "geometry",
        "aiming",
        "fusion",
        "sim",
        "planning",
        "spectra",
        "campaign",
        "modbus",
        "workflow",
        "demo",
    },
}

#: The names sldv_core exported before the layout (version 0.1.0 as first released)...
EXPORTED_BEFORE = {
    "atomic_file",
    "Scanner",
    "PRESETS",
    "estimate_pose",
    "Pose",
    "PoseResult",
    "TriangleMesh",
    "METHODS",
    "TargetSet",
    "read_targets",
    "calibrate_scanner",
    "CalibrationResult",
    "aim",
    "AimResult",
    "visible_from",
    "scan_order",
    "ScanList",
    "make_scan_list",
    "read_scan_list",
    "fuse",
    "FusionResult",
    "LineFuser",
    "fuse_campaign",
    "line_of_sight",
    "pose_direction_covariance",
    "SIGN_CONVENTION",
    "plan_placements",
    "PlacementPlan",
    "HeadPlan",
    "PlanOptions",
    "Campaign",
    "Placement",
    "Measurement",
    "StackBlock",
    "StoredFusion",
    "FusionWriter",
    "export_uff",
    "SimulatedRig",
    "Geometry",
    "read_geometry",
    "ModeSet",
    "read_modes",
    "read_ods",
    "mac",
    "correlate",
    "CorrelationResult",
    "SLDVError",
    "InputError",
    "TooFewTargetsError",
    "NonFiniteError",
    "ShapeMismatchError",
    "DuplicateTargetsError",
    "DegenerateGeometryError",
    "InputOutOfRangeError",
    "MissingRangesError",
    "ConvergenceError",
    "FileFormatError",
    "ImplausiblePoseError",
    "RegisterMapError",
    "DuplicateMeasurementError",
    "CampaignWriteError",
    "ReadOnlyCampaignError",
    "CampaignLockedError",
    "MissingDependencyError",
    "ControllerError",
    "ControllerConnectionError",
    "ControllerTimeout",
    "ModbusExceptionError",
    "MeasurementError",
    "SLDVWarning",
    "CalibrationWarning",
}
#: ... and each deliberate change since, with its reason.
ADDED = {
    "__version__": "the version, from sldv_core.version (one place, read by setup.cfg too)",
    "load_fusion": "the stored fusion of a campaign, as every reader of results shows it",
    "stale_fusion": "whether that stored fusion is older than its inputs",
    "PoseOptions": "the settings of estimate_pose's ml fit (noise model, outliers, calibration, iterations)",
}
REMOVED = {
    "StoredFusion": "storage internals: the stored fusion's reader, still sldv_core.campaign.StoredFusion",
    "FusionWriter": "storage internals: its writer, still sldv_core.campaign.FusionWriter",
}

#: Modules of the flat layout and where their public names went (the old paths no longer import).
MOVED = {
    "scanner": "pose",
    "targets": "pose",
    "calibration": "pose",
    "report": "pose",
    "mesh": "geometry",
    "modes": "geometry",
    "uff": "geometry",
    "sim_geometry": "sim",
    "campaign_fusion": "campaign",
}


def group_of(module: str) -> str:
    """The layout group of a module path relative to sldv_core (``pose._ml`` -> ``pose``)."""
    top = module.split(".")[0]
    return "base" if top in BASE else top


def _modules():
    for path in sorted(PKG.rglob("*.py")):
        rel = path.relative_to(PKG).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _imports(module: str, path: Path):
    """(imported sldv_core module, line, inside a function) for every import statement of a module."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    inside = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside |= {id(n) for n in ast.walk(fn) if isinstance(n, (ast.Import, ast.ImportFrom))}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level:
            base = package[: len(package) - node.level + 1]
            target = ".".join(base + ([node.module] if node.module else []))
            for alias in node.names:
                yield (
                    (target + "." + alias.name).strip(".") if not node.module else target,
                    node.lineno,
                    id(node) in inside,
                )
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            names = [node.module] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
            for name in names:
                yield (
                    (
                        name[len("sldv_core.") :]
                        if name.startswith("sldv_core.")
                        else ""
                        if name == "sldv_core"
                        else None
                    ),
                    node.lineno,
                    id(node) in inside,
                )


def test_each_group_imports_only_the_groups_below_it():
    wrong = []
    for module, path in _modules():
        if not module:
            continue  # sldv_core/__init__ re-exports everything
        mine = group_of(module)
        for target, line, _ in _imports(module, path):
            if target is None or target == "":
                continue
            theirs = group_of(target)
            if theirs != mine and theirs not in MAY_IMPORT[mine]:
                wrong.append(f"{path.relative_to(PKG)}:{line}: {mine} imports {target} ({theirs})")
            if mine == "base" and theirs == "base" and target.split(".")[0] not in BASE:
                wrong.append(f"{path.relative_to(PKG)}:{line}: base module imports {target}")
    assert wrong == []


def test_the_groups_have_no_cycle():
    edges = {g: set(allowed) for g, allowed in MAY_IMPORT.items()}
    order: list[str] = []

    def visit(g, seen=()):
        assert g not in seen, f"cycle: {' -> '.join((*seen, g))}"
        for h in sorted(edges[g]):
            visit(h, (*seen, g))
        if g not in order:
            order.append(g)

    for g in MAY_IMPORT:
        visit(g)
    assert order[0] == "base" and order[-1] == "cli"


def test_nothing_is_imported_inside_a_function_outside_the_command_line():
    # Optional packages come through sldv_core.optional.import_optional (a call, not an import
    # statement), so that a missing one is a one-line error naming the extra to install.
    inner = [
        f"{path.relative_to(PKG)}:{line}"
        for module, path in _modules()
        if group_of(module) != "cli"
        for _, line, inside in _imports(module, path)
        if inside
    ]
    assert inner == []


@pytest.mark.parametrize("package", ["pose", "geometry", "aiming", "fusion", "planning", "sim", "campaign"])
def test_each_subpackage_exports_its_public_names(package):
    mod = importlib.import_module(f"sldv_core.{package}")
    assert mod.__all__ and len(set(mod.__all__)) == len(mod.__all__)
    for name in mod.__all__:
        assert hasattr(mod, name), f"sldv_core.{package}.{name}"
        assert not name.startswith("_")
    # the modules inside are private: their names start with an underscore
    inside = [p.stem for p in (PKG / package).glob("*.py") if p.stem != "__init__"]
    assert inside and all(s.startswith("_") for s in inside)


def test_sldv_core_exports_are_pinned_and_each_change_is_listed():
    now = set(sldv_core.__all__)
    assert len(now) == len(sldv_core.__all__)
    assert now == (EXPORTED_BEFORE - set(REMOVED)) | set(ADDED)
    for name in now:
        assert hasattr(sldv_core, name), name


def test_sldv_core_reexports_every_exception():
    assert set(sldv_core.exceptions.__all__) <= set(sldv_core.__all__)


@pytest.mark.parametrize("old, new", sorted(MOVED.items()))
def test_the_flat_modules_are_gone_and_their_names_live_on(old, new):
    with pytest.raises(ImportError):
        importlib.import_module(f"sldv_core.{old}")
    assert set(importlib.import_module(f"sldv_core.{new}").__all__)


def test_the_version_has_one_home():
    from sldv_core.version import __version__

    assert sldv_core.__version__ is __version__
    setup_cfg = (PKG.parent / "setup.cfg").read_text(encoding="utf-8")
    assert "version = attr: sldv_core.version.__version__" in setup_cfg
