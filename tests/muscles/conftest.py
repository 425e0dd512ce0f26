"""Fixtures: the analytic phantom's skin and bones (support.phantom_surfaces), placed
template muscles."""

import pytest


@pytest.fixture(scope="session")
def phantom():
    """dict: face (pipeline.model.Surface), bones (BoneSurfaces), landmarks, truth, model."""
    from support.phantom_surfaces import phantom_surfaces

    from pipeline import muscles as M
    from pipeline.model import Surface
    from sample_volumes import _truth as T

    fp, ft, uv, bp, bt, seg, model = phantom_surfaces()
    face = Surface(fp, ft, uv)
    bones = M.BoneSurfaces.from_arrays(bp, bt, seg)
    return {"face": face, "bones": bones, "landmarks": T.landmarks(model),
            "truth": T.muscles(model), "model": model}


@pytest.fixture(scope="session")
def placed(phantom):
    from pipeline import muscles as M

    return M.place_muscles(phantom["landmarks"], phantom["face"], phantom["bones"])
