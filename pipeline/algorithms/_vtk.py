"""The one place VTK is imported for the adapters: their base class.

The update helper every ``Update()`` goes through, :func:`run_algorithm`,
lives in :mod:`pipeline.io` (the core uses it too) and is re-exported here.
"""

from __future__ import annotations

from typing import Any

from vtkmodules.util.vtkAlgorithm import VTKPythonAlgorithmBase

from ..errors import FaceFEMError
from ..io import output_of, run_algorithm

__all__ = ["VTKPythonAlgorithmBase", "run_algorithm", "output_of"]


class FaceFEMAlgorithm(VTKPythonAlgorithmBase):
    """Base for FaceFEM adapters: keeps a FaceFEM error raised in ``RequestData``.

    VTK swallows Python exceptions raised inside ``RequestData`` (it prints
    them and marks the update failed). Subclasses implement
    :meth:`request_data`; an exception is stored and re-raised by
    :func:`run_algorithm` with its original type and message.
    """

    _facefem_error: BaseException | None = None

    def RequestData(self, request: Any, in_info: Any, out_info: Any) -> int:  # noqa: N802
        try:
            self.request_data(request, in_info, out_info)
        except FaceFEMError as exc:
            self._facefem_error = exc
            return 0
        except Exception as exc:  # noqa: BLE001 - re-raised by run_algorithm
            self._facefem_error = exc
            return 0
        return 1

    def request_data(self, request: Any, in_info: Any, out_info: Any) -> None:
        raise NotImplementedError

    def _set(self, name: str, value: Any) -> None:
        """Set attribute ``name`` and call ``Modified()`` only when it changes."""
        if getattr(self, name, object()) != value:
            setattr(self, name, value)
            self.Modified()


__all__.append("FaceFEMAlgorithm")
