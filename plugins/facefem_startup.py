"""ParaView start-up script of ``facefem paraview [MODEL]`` (run with ``paraview --script``).

Loads the FaceFEM plugin (``FACEFEM_PLUGIN``), opens the model named by
``FACEFEM_MODEL`` (its ``model.facefem`` manifest) with the FaceFEM model reader and
shows the face, then runs the user's script ``FACEFEM_THEN`` if one is given
(``facefem paraview MODEL --then SCRIPT``).
"""

import os

from paraview.simple import (  # noqa: F401 - the names the user's script expects
    GetActiveViewOrCreate,
    LoadPlugin,
    Render,
    ResetCamera,
    Show,
)

LoadPlugin(os.environ["FACEFEM_PLUGIN"], remote=False, ns=globals())
_model = os.environ.get("FACEFEM_MODEL")
if _model:
    facefem_model = FaceFEMmodelreader(FileName=_model)  # noqa: F821 - added by LoadPlugin
    _view = GetActiveViewOrCreate("RenderView")
    Show(facefem_model, _view)
    ResetCamera(_view)
    Render(_view)
_then = os.environ.get("FACEFEM_THEN")
if _then:
    with open(_then, encoding="utf-8") as _fh:
        exec(compile(_fh.read(), _then, "exec"), globals())  # noqa: S102 - the user's script
