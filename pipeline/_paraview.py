"""``facefem paraview [MODEL]``: the installed ParaView with the FaceFEM plugin loaded.

ParaView 5.11's Python plugin loader needs ``inspect.getargspec`` on Python 3.11:
``plugins/pv511_shim`` goes on ``PYTHONPATH``. The plugin is loaded, and the model
opened, by ``plugins/facefem_startup.py`` (``paraview --script``), so the user has
no *Load Plugin* step.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Sequence
from pathlib import Path

from .errors import InputError

__all__ = ["paraview_command", "launch_paraview", "PLUGINS"]

#: The plugin folder of this checkout.
PLUGINS = Path(__file__).resolve().parents[1] / "plugins"

INSTALL_HINT = ("ParaView is not installed (no 'paraview' on PATH): on Debian or Ubuntu "
                "'apt install paraview' (5.11), elsewhere the binaries of paraview.org; then run "
                "facefem paraview again")


def paraview_command(model: str | os.PathLike | None = None, *,
                     then: str | os.PathLike | None = None, executable: str | None = None,
                     extra: Sequence[str] = ()) -> tuple[list[str], dict[str, str]]:
    """The command line and environment that start ParaView with the plugin (and model).

    Raises
    ------
    InputError
        ParaView is not installed (with how to install it), the model is not a
        model folder, or the ``then`` script does not exist.
    """
    from .model import manifest_of

    exe = executable or shutil.which("paraview")
    if exe is None:
        raise InputError(INSTALL_HINT)
    env = dict(os.environ)
    shim = str(PLUGINS / "pv511_shim")
    env["PYTHONPATH"] = shim + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["FACEFEM_PLUGIN"] = str(PLUGINS / "facefem_paraview.py")
    env.pop("FACEFEM_MODEL", None)
    env.pop("FACEFEM_THEN", None)
    if model is not None:
        env["FACEFEM_MODEL"] = str(manifest_of(model))
    if then is not None:
        if not Path(then).is_file():
            raise InputError(f"--then {then}: no such script")
        env["FACEFEM_THEN"] = str(Path(then).resolve())
    cmd = [exe, f"--script={PLUGINS / 'facefem_startup.py'}", *extra]
    return cmd, env


def launch_paraview(model=None, *, then=None, extra: Sequence[str] = ()) -> int:
    """Start ParaView (blocks until it exits); its exit code."""
    cmd, env = paraview_command(model, then=then, extra=extra)
    return subprocess.call(cmd, env=env)
