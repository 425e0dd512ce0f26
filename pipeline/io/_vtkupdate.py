"""The one update helper of every VTK algorithm in FaceFEM.

Every ``Update()`` goes through :func:`run_algorithm`, which turns VTK error
events (and Python exceptions raised inside a FaceFEM adapter's
``RequestData``) into :class:`pipeline.errors.VTKPipelineError` instead of
letting VTK print them and return an empty output. It lives in ``io``, the
lowest layer that touches VTK, so that the core's readers, writers and
filters use it without importing the adapter layer (``pipeline.algorithms``).
"""

from __future__ import annotations

from typing import Any

from vtkmodules.util.misc import calldata_type
from vtkmodules.vtkCommonCore import VTK_STRING, vtkCommand, vtkLogger

from ..errors import VTKPipelineError

__all__ = ["run_algorithm", "output_of"]


# The executive's own "returned failure" report goes to vtkLogger; the
# algorithm's error event carries the useful text, which we raise instead.
vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_OFF)


class _ErrorObserver:
    def __init__(self) -> None:
        self.messages: list[str] = []

        @calldata_type(VTK_STRING)
        def on_error(caller: Any, event: str, calldata: Any = None) -> None:
            self.messages.append(_clean(str(calldata) if calldata is not None else event))

        self.callback = on_error


def _clean(message: str) -> str:
    """The human part of a VTK error text ("...(0x...): Error opening file x")."""
    lines = [ln.strip() for ln in message.strip().splitlines() if ln.strip()]
    text = lines[-1] if lines else message
    return text.split("): ", 1)[-1]


def run_algorithm(algorithm: Any, port: int = 0) -> Any:
    """Update ``algorithm`` and return a shallow copy of its output on ``port``.

    Raises
    ------
    FaceFEMError
        Re-raised unchanged when ``RequestData`` of a FaceFEM adapter raised one
        (a user error keeps its own clear message).
    VTKPipelineError
        When VTK reported an error event, or the update failed.
    """
    observer = _ErrorObserver()
    tags = [algorithm.AddObserver(vtkCommand.ErrorEvent, observer.callback)]
    executive = algorithm.GetExecutive()
    tags_exec = executive.AddObserver(vtkCommand.ErrorEvent, observer.callback)
    # An observed error event is not printed; global warning display must
    # stay on or VTK does not invoke the event at all.
    try:
        ok = algorithm.Update(port) if port else algorithm.Update()
    finally:
        for t in tags:
            algorithm.RemoveObserver(t)
        executive.RemoveObserver(tags_exec)
    pending = getattr(algorithm, "_facefem_error", None)
    if pending is not None:
        algorithm._facefem_error = None
        raise pending
    if observer.messages or ok == 0:
        text = observer.messages[0] if observer.messages else "update failed"
        raise VTKPipelineError(f"{algorithm.GetClassName()}: {text}")
    out = algorithm.GetOutputDataObject(port)
    copy = out.NewInstance()
    copy.ShallowCopy(out)
    return copy


def output_of(algorithm: Any, port: int = 0) -> Any:
    """Alias of :func:`run_algorithm`, reads better at call sites that only fetch."""
    return run_algorithm(algorithm, port)
