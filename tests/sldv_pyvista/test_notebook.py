"""examples/ods_notebook.ipynb, executed by nbclient under a real kernel of this Python; its outputs are checked.

The kernel is this interpreter (the venv's) with this checkout on its PYTHONPATH, from a kernelspec
written into a temporary folder, with Jupyter's and IPython's folders there too (nothing in the home
folder). Off-screen, no display: VTK draws with EGL. The checks are on what the notebook shows: the
static backend's PNGs by their pixels, the html backend's exported vtk.js scene by its data sets, the
widgets' stored state, and no error.
"""

from __future__ import annotations

import base64
import doctest
import io
import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyvista")
nbformat = pytest.importorskip("nbformat", reason="nbformat is in the [test] extra")
nbclient = pytest.importorskip("nbclient", reason="nbclient is in the [test] extra")
pytest.importorskip("ipykernel", reason="ipykernel is in the [test] extra")
pytest.importorskip("ipywidgets", reason="ipywidgets is in the [test] extra")
pytest.importorskip("anywidget", reason="anywidget is in the [test] extra")

from jupyter_client.kernelspec import KernelSpecManager  # noqa: E402
from jupyter_client.manager import KernelManager  # noqa: E402
from PIL import Image  # noqa: E402

from sldv_core import InputError  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "examples" / "ods_notebook.ipynb"
KERNEL = "sldv-test-kernel"
WIDGET_VIEW = "application/vnd.jupyter.widget-view+json"


def _kernel_manager(tmp: Path) -> KernelManager:
    """A kernel of this Python with this checkout on its path, from a kernelspec in ``tmp``."""
    spec = tmp / "kernels" / KERNEL
    spec.mkdir(parents=True)
    env = {
        "PYTHONPATH": os.pathsep.join([str(ROOT), str(ROOT / "plugin")]),
        "MPLBACKEND": "Agg",
        "IPYTHONDIR": str(tmp / "ipython"),
    }
    if not os.environ.get("DISPLAY"):
        env["VTK_DEFAULT_OPENGL_WINDOW"] = "vtkEGLRenderWindow"
    argv = [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"]
    (spec / "kernel.json").write_text(
        json.dumps({"argv": argv, "display_name": KERNEL, "language": "python", "env": env})
    )
    return KernelManager(kernel_name=KERNEL, kernel_spec_manager=KernelSpecManager(kernel_dirs=[str(tmp / "kernels")]))


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("notebook")
    saved = {k: os.environ.get(k) for k in ("JUPYTER_RUNTIME_DIR", "JUPYTER_DATA_DIR", "JUPYTER_CONFIG_DIR")}
    for k in saved:  # connection files and the like go here, not into the home folder
        os.environ[k] = str(tmp / k.lower())
    try:
        nb = nbformat.read(NOTEBOOK, as_version=4)
        probe = "import sys, os\nprint(sys.executable)\nprint(os.environ['PYTHONPATH'])"
        nb.cells.append(nbformat.v4.new_code_cell(probe, metadata={"tags": ["probe"]}))
        client = nbclient.NotebookClient(
            nb, km=_kernel_manager(tmp), timeout=600, resources={"metadata": {"path": str(tmp)}}
        )
        client.execute()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    nbformat.write(nb, tmp / "executed.ipynb")  # kept for a look when a test fails
    return nb


def _cell(nb, tag):
    cells = [c for c in nb.cells if tag in c.metadata.get("tags", [])]
    assert len(cells) == 1, tag
    return cells[0]


def _png(nb, tag) -> np.ndarray:
    pngs = [o["data"]["image/png"] for o in _cell(nb, tag).outputs if "image/png" in o.get("data", {})]
    assert len(pngs) == 1, (tag, _cell(nb, tag).outputs)
    return np.asarray(Image.open(io.BytesIO(base64.b64decode(pngs[0]))).convert("RGB")).astype(int)


def _widget_state(nb, tag) -> dict:
    views = [o["data"][WIDGET_VIEW] for o in _cell(nb, tag).outputs if WIDGET_VIEW in o.get("data", {})]
    assert len(views) == 1, (tag, _cell(nb, tag).outputs)
    return nb.metadata["widgets"]["application/vnd.jupyter.widget-state+json"]["state"][views[0]["model_id"]]


def _polydata(scene_b64: str) -> list[dict]:
    """The vtk.js scene's data sets: each one's point count and its points (from the exported arrays)."""
    archive = zipfile.ZipFile(io.BytesIO(base64.b64decode(scene_b64)))
    index = json.loads(archive.read("index.json"))
    found = []

    def walk(node):
        if node.get("type") == "vtkPolyData":
            pts = node["properties"]["points"]
            raw = base64.b64decode(index["hashes"][pts["hash"]]["content"])
            dtype = {"Float64Array": np.float64, "Float32Array": np.float32}[pts["dataType"]]
            found.append({"n_points": pts["size"] // 3, "points": np.frombuffer(raw, dtype).reshape(-1, 3)})
        for child in node.get("dependencies", []):
            walk(child)

    walk(index["scene"])
    return found


def test_the_notebook_runs_in_a_kernel_of_this_python_with_this_checkout(executed):
    out = "".join(o.get("text", "") for o in _cell(executed, "probe").outputs).splitlines()
    assert out[0] == sys.executable
    assert out[1].split(os.pathsep)[:2] == [str(ROOT), str(ROOT / "plugin")]


def test_no_cell_gave_an_error_or_a_traceback(executed):
    for cell in executed.cells:
        if cell.cell_type != "code":
            continue
        for o in cell.outputs:
            assert o["output_type"] != "error", (cell.source, o)
            assert "Traceback" not in o.get("text", ""), (cell.source, o)
        assert cell.execution_count is not None


def test_static_backend_pngs_change_with_the_phase_and_the_line(executed):
    first, quarter, line2 = (_png(executed, t) for t in ("static-phase-0", "static-phase-90", "static-line-1"))
    assert first.shape == (400, 640, 3)
    # The plate is drawn (light grey) and the arrows are coloured (viridis), in each picture.
    for img in (first, quarter, line2):
        coloured = (img.max(axis=2) - img.min(axis=2)) > 60
        assert coloured.sum() > 500
    # A quarter cycle later the arrows have moved; the other line is another shape again.
    assert (np.abs(first - quarter).sum(axis=2) > 30).sum() > 500
    assert (np.abs(quarter - line2).sum(axis=2) > 30).sum() > 500


def test_the_static_image_widget_shows_the_last_png(executed):
    state = executed.metadata["widgets"]["application/vnd.jupyter.widget-state+json"]["state"]
    images = [s for s in state.values() if s["model_name"] == "ImageModel"]
    assert len(images) == 1
    shown = images[0]["buffers"][0]["data"]  # the image widget's bytes, as the kernel last sent them
    img = np.asarray(Image.open(io.BytesIO(base64.b64decode(shown))).convert("RGB")).astype(int)
    assert np.array_equal(img, _png(executed, "static-line-1"))
    sliders = [s["state"] for s in state.values() if s["model_name"] in ("FloatSliderModel", "SelectionSliderModel")]
    by_name = {s["description"]: s for s in sliders}
    assert len(sliders) == 4 and set(by_name) == {"phase (deg)", "line"}  # two per widget
    # The static widget's sliders are where the notebook put them; its line slider names the frequencies.
    assert [s["value"] for s in sliders if s["description"] == "phase (deg)"] == [90.0, 90.0]
    assert sorted(s["index"] for s in sliders if s["description"] == "line") == [0, 1]
    assert all(s["_options_labels"] == ["45.696 Hz", "123.379 Hz"] for s in sliders if s["description"] == "line")


def test_html_backend_holds_the_scene_and_is_exported_again_on_a_phase_change(executed):
    from sldv_core.sim import SimulatedRig

    rig = SimulatedRig.default(seed=0, n_points=40)
    before, after = (_widget_state(executed, t) for t in ("html-phase-0", "html-phase-90"))
    assert before["state"]["_model_name"] == "AnyModel" and after["state"]["_model_name"] == "AnyModel"
    sets0, sets90 = _polydata(before["state"]["scene"]), _polydata(after["state"]["scene"])
    # The structure: the campaign mesh's vertices, where they are.
    plates = [s for s in sets0 if s["n_points"] == len(rig.mesh.vertices)]
    assert plates and np.allclose(plates[0]["points"], rig.mesh.vertices)
    # The arrows: one mesh of 101 vertices per fused point (vtk.js draws no instanced glyphs).
    from sldv_pyvista.ods_view import arrow_source

    per_arrow = arrow_source().n_points
    arrows0 = [s for s in sets0 if s["n_points"] % per_arrow == 0 and s["n_points"] != len(rig.mesh.vertices)]
    arrows90 = [s for s in sets90 if s["n_points"] == arrows0[0]["n_points"]]
    assert len(arrows0) == 1 and len(arrows90) == 1
    assert np.abs(arrows0[0]["points"] - arrows90[0]["points"]).max() > 1.0  # moved by the phase, mm


def test_the_html_backend_scene_draws_in_headless_chromium(executed, tmp_path):
    # The page the scene widget puts in its iframe (trame-vtk's viewer page and the exported scene),
    # opened by a real browser: vtk.js draws the plate in grey and the arrows in viridis colours.
    from trame_vtk.tools.vtksz2html import write_html

    chromium = shutil.which("chromium")
    if chromium is None:
        pytest.skip("chromium is required (Debian package chromium); ./dev/test installs it as root")
    page, shot = tmp_path / "scene.html", tmp_path / "scene.png"
    with page.open("w", encoding="utf-8") as fh:
        write_html(base64.b64decode(_widget_state(executed, "html-phase-0")["state"]["scene"]), fh)
    subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--virtual-time-budget=15000",
            "--window-size=640,400",
            f"--screenshot={shot}",
            page.as_uri(),
        ],
        capture_output=True,
        timeout=180,
    )
    assert shot.exists(), "chromium wrote no screenshot"
    img = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    mid = img[80:340, 120:520]
    assert ((mid.max(axis=2) - mid.min(axis=2)) > 60).sum() > 500  # the arrows
    grey = (np.ptp(mid, axis=-1) < 12) & (mid.mean(axis=-1) > 90) & (mid.mean(axis=-1) < 230)
    assert grey.sum() > 2000  # the plate and the clamp
    assert img[5, 5].tolist() == [255, 255, 255]


def test_the_notebook_is_committed_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(not c.outputs and c.execution_count is None for c in code)
    assert "widgets" not in nb.metadata


def test_ods_widget_docstring_example_runs():
    import sldv_pyvista.notebook as module

    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS)
    assert result.attempted and result.failed == 0


@pytest.mark.parametrize(
    "kwargs,message",
    [
        ({"backend": "trame"}, "backend must be one of 'static', 'html'; got 'trame'"),
        ({"line": 1}, "line 1 does not exist: the campaign has 1 lines"),
        ({"phase_deg": float("nan")}, "phase_deg must be a finite angle in degrees; got nan"),
        ({"window_size": (8, 8)}, "window_size must be at least 16 x 16 pixels; got (8, 8)"),
    ],
)
def test_bad_arguments_are_one_line_input_errors(demo_campaign_path, kwargs, message):
    from sldv_pyvista.notebook import ods_widget

    with pytest.raises(InputError) as err:
        ods_widget(demo_campaign_path, **kwargs)
    assert str(err.value) == message


def test_without_ipywidgets_the_plugin_imports_and_the_widget_says_what_to_install(demo_campaign_path):
    # A fresh interpreter where ipywidgets cannot be imported (a None entry in sys.modules blocks it).
    code = (
        "import sys; sys.modules['ipywidgets'] = None\n"
        "import sldv_pyvista\n"
        "from sldv_core import MissingDependencyError\n"
        "try:\n"
        f"    sldv_pyvista.ods_widget({str(demo_campaign_path)!r})\n"
        "except MissingDependencyError as exc:\n"
        "    print(exc)\n"
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "plugin")]))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "the notebook widgets of sldv_pyvista needs ipywidgets: pip install 'sldv[notebook]'\n"


@pytest.mark.parametrize("backend", ["static", "html"])
def test_what_the_result_rests_on_is_written_above_the_scene(tmp_path, backend):
    # A campaign with no stored fusion is fused in memory, without LDV noise: the notes say so, in the text
    # line (vtk.js draws no 2D text, so not in the scene), as on every picture.
    from sldv_core import Campaign, SimulatedRig, aim
    from sldv_pyvista.notebook import ods_widget

    rig = SimulatedRig.default(seed=1, n_points=12)
    c = Campaign.create(
        tmp_path / "run.sldv",
        mesh=rig.mesh,
        point_ids=rig.point_ids,
        points=rig.measurement_points,
        normals=rig.normals,
    )
    for k, head in enumerate(rig.heads):
        pid = c.add_placement(rig.scanner, pose=head)
        for point, x in zip(rig.point_ids, aim(rig.scanner, head, rig.measurement_points).inputs):
            c.append_measurement(pid, point, rig.measure_los(k, x[None]), frequency_hz=[45.0], inputs=x)
    w = ods_widget(c, backend=backend, window_size=(160, 120))
    try:
        assert w.fusion.notes and w.fusion.notes[0].startswith("not stored: fused in memory")
        assert "note: not stored: fused in memory" in w.title.value
        assert w.title.value.count("note: ") == len(w.fusion.notes)
        assert "ODS at 45 Hz (line 1 of 1): real part at phase 0 deg (12 of 12 points fused)" in w.title.value
        assert "sldv notes" not in w.plotter.actors
    finally:
        w.close()


def test_a_missing_file_is_named(tmp_path):
    from sldv_pyvista.notebook import ods_widget

    with pytest.raises(InputError, match=r"nothere\.sldv: no such campaign file"):
        ods_widget(tmp_path / "nothere.sldv")
