"""`sldv controller-sim`'s rehearsal files: the plan it plays (--plan), what it writes (--rig-out), what it says.

A plan is the JSON `sldv plan --format json` prints: each head's ``position_mm`` (the head frame's
origin) and ``quaternion_xyzw`` (head to structure), and the ``geometry`` it was made for (nodes and
bounds, so that a plan made for another structure is refused). The rig folder holds what a user
needs to drive the simulator and to judge the result afterwards:

- ``targets.csv``: the registration targets, ``name,x,y,z`` (mm), for `sldv register-targets --targets`;
- ``scanner.toml``: the simulated head, for ``--scanner`` (`sldv campaign add-placement`, `sldv plan`);
- ``truth.json``: every head's true pose, the head played, the frequency, the noise figures;
- ``truth_ods.uff``: the ODS the structure vibrates in, at its nodes (UFF 15 + 55), for `sldv correlate`.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from ..exceptions import FileFormatError, InputError

__all__ = ["read_plan", "write_rig", "describe", "RIG_FILES"]

RIG_FILES = ("targets.csv", "scanner.toml", "truth_ods.uff", "truth.json")


def geometry_stamp(geometry) -> dict:
    """What a plan records of the geometry it was made for: node count and bounds, mm."""
    lo, hi = geometry.bounds_mm()
    return {"source": str(geometry.source), "nodes": int(geometry.n_nodes), "bounds_mm": [lo.tolist(), hi.tolist()]}


def _bad(path, why) -> FileFormatError:
    return FileFormatError(f"{path}: not a plan of `sldv plan --format json`: {why}")


def read_plan(path, geometry) -> list:
    """The planned poses (head to structure) in ``path``, checked against ``geometry``."""
    from scipy.spatial.transform import Rotation

    from ..pose import Pose
    from ..validation import read_text

    text = read_text(path, "plan file")
    try:
        plan = json.loads(text)
    except ValueError as exc:
        raise _bad(path, f"not JSON ({exc})") from None
    heads = plan.get("heads") if isinstance(plan, dict) else None
    if not isinstance(heads, list) or not heads:
        raise _bad(path, 'no "heads" list')
    poses = []
    for k, h in enumerate(heads):
        label = h.get("label", f"#{k}") if isinstance(h, dict) else f"#{k}"
        try:
            pos = np.array(h["position_mm"], dtype=float)
            quat = np.array(h["quaternion_xyzw"], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise _bad(
                path, f"head {k} ({label}) needs position_mm [x, y, z] and quaternion_xyzw [x, y, z, w]"
            ) from None
        if pos.shape != (3,) or quat.shape != (4,) or not (np.isfinite(pos).all() and np.isfinite(quat).all()):
            raise _bad(path, f"head {k} ({label}): position_mm must be 3 numbers and quaternion_xyzw 4")
        if abs(np.linalg.norm(quat) - 1.0) > 1e-6:
            raise _bad(path, f"head {k} ({label}): quaternion_xyzw is not a unit quaternion")
        poses.append((str(label), Pose(Rotation.from_quat(quat), pos)))
    made_for = plan.get("geometry")
    if isinstance(made_for, dict):
        have = geometry_stamp(geometry)
        lo, hi = np.array(have["bounds_mm"])
        try:
            theirs = np.array(made_for["bounds_mm"], dtype=float)
            n = int(made_for["nodes"])
        except (KeyError, TypeError, ValueError):
            raise _bad(path, 'its "geometry" needs nodes and bounds_mm') from None
        tol = 1e-6 * float(np.linalg.norm(hi - lo)) + 1e-3
        if n != have["nodes"] or theirs.shape != (2, 3) or np.abs(theirs - [lo, hi]).max() > tol:
            raise InputError(
                f"{path} was made for another geometry ({made_for.get('source', '?')}: {n} nodes) than "
                f"{geometry.source} ({have['nodes']} nodes, bounds {_box(lo, hi)} mm)"
            )
    return poses


def _box(lo, hi) -> str:
    return " to ".join("(" + ", ".join(f"{c:.4g}" for c in p) + ")" for p in (lo, hi))


def check_outputs(folder, inputs) -> Path:
    """The rig folder, refused when it is a file or when one of its files would replace an input."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"--rig-out {out}: is a file; give a folder (made if missing)")
    given = {Path(p).resolve(): opt for opt, p in inputs if p}
    for name in RIG_FILES:
        hit = given.get((out / name).resolve())
        if hit:
            raise InputError(f"--rig-out {out} would write {name} over the {hit} file; give another folder")
    return out


def write_rig(folder, rig, *, head: int, labels, geometry, seed: int, sources: dict) -> dict:
    """Write the rig's files into ``folder`` (each atomically; truth.json last); returns their paths."""
    from ..atomic import atomic_write_text
    from ..campaign import Campaign
    from ..geometry import export_uff

    folder.mkdir(parents=True, exist_ok=True)
    paths = {name: folder / name for name in RIG_FILES}
    t = rig.targets
    rows = ["# sldv controller-sim: registration targets, structure frame, mm", "name,x,y,z"]
    rows += [f"{n},{x!r},{y!r},{z!r}" for n, (x, y, z) in zip(t.names, t.points.tolist())]
    atomic_write_text(paths["targets.csv"], "\n".join(rows) + "\n")
    rig.scanner.save(paths["scanner.toml"])
    ods = rig.shape.values  # the NodalShape at the geometry's nodes: the truth at every node
    c = Campaign(point_ids=[str(int(n)) for n in geometry.node_ids], points=geometry.nodes)
    export_uff(paths["truth_ods.uff"], c, ods=ods, ods_frequency_hz=[rig.frequency_hz], spectra=False)
    truth = {
        "geometry": str(sources.get("geometry")),
        "plan": sources.get("plan"),
        "head_played": int(head),
        "heads": [
            {
                "index": k,
                "label": labels[k],
                "translation_mm": p.translation.tolist(),
                "quaternion_xyzw": p.rotation.as_quat().tolist(),
                "rotation_vector_rad": p.rotation.as_rotvec().tolist(),
            }
            for k, p in enumerate(rig.heads)
        ],
        "frequency_hz": float(rig.frequency_hz),
        "vibration": getattr(rig, "description", ""),
        "ldv_sigma_mm_s": float(rig.ldv_sigma_mm_s),
        "input_sigma_v": float(rig.input_sigma),
        "seed": int(seed),
        "targets": paths["targets.csv"].name,
        "scanner": paths["scanner.toml"].name,
        "ods": paths["truth_ods.uff"].name,
    }
    atomic_write_text(paths["truth.json"], json.dumps(truth, indent=2) + "\n")
    return paths


def describe(rig, *, head: int, labels, plan, paths, operator) -> list[str]:
    """What the simulator plays, in lines: the head and its pose, the targets, frequency, noise, scanner."""
    pose = rig.heads[head]
    x, y, z = pose.translation
    angle = math.degrees(np.linalg.norm(pose.rotation.as_rotvec()))
    aim = pose.translation + 1000.0 * pose.rotation.apply([-1.0, 0.0, 0.0])  # the home beam (-x')
    where = f" of {plan}" if plan else ""
    t = rig.targets
    names = ", ".join(t.names[:8]) + (", ..." if len(t.names) > 8 else "")
    target_file = f" in {paths['targets.csv']}" if paths else " (--rig-out DIR writes them, name,x,y,z)"
    lines = [
        f"head {head} ({labels[head]}{where}) of {len(rig.heads)}: at ({x:.1f}, {y:.1f}, {z:.1f}) mm, "
        f"rotation {angle:.2f} deg, home beam toward ({aim[0]:.1f}, {aim[1]:.1f}, {aim[2]:.1f}) mm",
        f"vibration: {getattr(rig, 'description', None) or f'at {rig.frequency_hz:g} Hz'}",
        f"targets: {len(t.names)} ({names}){target_file}",
        f"LDV noise: {rig.ldv_sigma_mm_s:g} mm/s (each of the real and imaginary parts); "
        f"registration input noise {rig.input_sigma:g} V",
        f"scanner: {rig.scanner.name}" + (f" ({paths['scanner.toml']})" if paths else ""),
    ]
    if paths:
        lines.append(f"truth: {paths['truth.json']} (poses, frequency), {paths['truth_ods.uff']} (the ODS)")
    if operator:
        lines.append(
            f"operator: holds the beam on each target for {operator} settled feedback reads "
            f"(sldv register-targets --samples {operator} --interval 0.5)"
        )
    return lines
