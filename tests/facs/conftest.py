"""Fixtures shared with tests/muscles: the analytic phantom surfaces and a phantom FEM."""

import numpy as np
import pytest


@pytest.fixture(scope="session")
def phantom_fem():
    """The phantom face as an FEM model with placed muscles and a jaw (springs to bone).

    Springs tie every skin vertex to a point 8 mm inside it along the normal;
    those of the lower face in front of the mandible move with the jaw.
    """
    from support.phantom_surfaces import phantom_surfaces

    from pipeline import facs as F
    from pipeline import fem
    from pipeline import muscles as M
    from pipeline.model import FaceSolver, JawHinge, SoftTissue, Surface
    from sample_volumes import _truth as T

    fp, ft, uv, bp, bt, seg, model = phantom_surfaces()
    face = Surface(fp, ft, uv)
    bones = M.BoneSurfaces.from_arrays(bp, bt, seg)
    landmarks = T.landmarks(model)
    placed = M.place_muscles(landmarks, face, bones)
    k = 0.02 * face.areas / face.areas.mean()
    anchors = fp - 8.0 * face.normals
    tissue = SoftTissue(anchor=anchors, point=fp, point_uv=uv, k=k,
                        segment=np.zeros(len(fp), int), alpha=0.05, beta=0.5,
                        boundary=fem.TriMesh(uv, ft).boundary_vertices(),
                        node=np.arange(len(fp)))
    face_solver = FaceSolver(face, tissue)
    basis, system, solver = face_solver.basis, face_solver.system, face_solver.factor
    mand = bones.surfaces["mandible"]
    _, d_m, _, _ = mand.closest(anchors)
    _, d_s, _, _ = bones.surfaces["skull"].closest(anchors)
    on_mandible = (d_m < d_s) & (fp[:, 2] < -58.0)
    cond = T.condylar_axis(model)
    jaw = F.JawModel(anchors, on_mandible, JawHinge.from_axis(cond))
    return {"face": face, "bones": bones, "landmarks": landmarks, "muscles": placed,
            "basis": basis, "system": system, "solver": solver, "face_solver": face_solver,
            "jaw": jaw, "model": model}


@pytest.fixture(scope="session")
def phantom_library(phantom_fem):
    from pipeline import facs as F

    p = phantom_fem
    return F.build_au_library(p["basis"], p["solver"], p["face"], p["muscles"],
                              system=p["system"], jaw=p["jaw"], bones=p["bones"], level=2)
