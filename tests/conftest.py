"""Shared test helpers.

``require(name, ok)``: a test that needs a system component calls it; when
the component is missing the test is skipped on a developer machine but
*fails* under ``CI=true`` (skipping is not passing).

``small_model``: the small phantom and its model from the whole chain (3000 face
vertices, with the AU library), built once per session for the tests that need a real
model folder (the bad-input catalogue copies it; the fit tests read it).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
HEADSQ = SHARED / "real_volumes" / "headsq" / "quarter.nhdr"


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


def require(component: str, available: bool) -> None:
    """Skip (locally) or fail (under CI=true) when ``component`` is missing."""
    if available:
        return
    if in_ci():
        pytest.fail(f"required component missing under CI: {component}")
    pytest.skip(f"{component} not available")


@pytest.fixture(scope="session")
def headsq_path() -> Path:
    require(f"the real head CT at {HEADSQ}", HEADSQ.is_file())
    return HEADSQ


README = Path(__file__).resolve().parents[1] / "README.md"


def readme_script() -> str:
    """The README's scripting example (the python block of its *Scripting* section)."""
    text = README.read_text(encoding="utf-8")
    section = text.split("## Scripting", 1)[1].split("\n## ", 1)[0]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


@pytest.fixture(scope="session")
def readme_run(tmp_path_factory):
    """The README's scripting example run as it stands, once per session, in a folder that
    has what ``make demo`` writes first (the full phantom in ``demo_output/phantom``).

    Returns the folder and the script's variables (model, smile, post, post_smile).
    """
    import contextlib
    import io

    from sample_volumes import make_phantom, write_phantom

    try:
        import pyvista  # noqa: F401
    except ImportError:
        require("pyvista (the scripting API's meshes)", False)
    work = tmp_path_factory.mktemp("readme")
    write_phantom(make_phantom("full", seed=0), work / "demo_output" / "phantom")
    old = os.getcwd()
    out = io.StringIO()
    os.chdir(work)
    try:
        scope: dict = {"__name__": "__readme__"}
        with contextlib.redirect_stdout(out):
            exec(compile(readme_script(), str(README), "exec"), scope)  # noqa: S102
    finally:
        os.chdir(old)
    scope["stdout"] = out.getvalue()
    return work, scope


@pytest.fixture(scope="session")
def phantom_model(tmp_path_factory):
    """The small phantom through the acquisition and tissue stages (3000 face vertices):
    the model folder, the phantom and the tissue model; built once per session."""
    import json

    from pipeline.acquisition import run_acquisition
    from pipeline.tissue import run_tissue
    from sample_volumes import make_phantom

    ph = make_phantom("small", seed=0)
    out = tmp_path_factory.mktemp("phantom_model")
    run_acquisition(ph.ct, out_dir=out, labels=ph.labels, landmarks=ph.truth["landmarks"],
                    target_vertices=3000, picture=False)
    (out / "condylar_axis.json").write_text(json.dumps(ph.truth["condylar_axis"]))
    tissue = run_tissue(out)["model"]
    return out, ph, tissue


@pytest.fixture(scope="session")
def small_model(tmp_path_factory):
    """The small phantom (seed 0; ``phantom``: name -> file, as ``write_phantom`` gives)
    and ``model``, the folder ``facefem run`` makes of it (3000 face vertices, AU library,
    no pictures). Read only: copy it to change it."""
    from pipeline._chain import run_pipeline
    from sample_volumes import make_phantom, write_phantom

    root = tmp_path_factory.mktemp("small_model")
    written = write_phantom(make_phantom("small", seed=0), root / "ph")
    run_pipeline(written["ct"], root / "model", labels_path=written["labels"],
                 condylar_axis_path=written["truth"], target_vertices=3000, pictures=False)
    return {"phantom": dict(written), "model": root / "model"}
