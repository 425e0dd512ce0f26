"""Running the ParaView plugin in real ParaView 5.11 (pvpython) from the tests.

``run_script(script, tmp_path, *args)`` runs a pvpython script that starts with
:data:`HEADER` (the plugin loaded, ``save(proxy, path, port)`` writing an output with
VTK's own writers, so that the comparison does not rest on FaceFEM code in pvpython)
and prints one ``RESULT{json}`` line; it returns that dict and pvpython's output.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

from tests.conftest import require

ROOT = Path(__file__).resolve().parents[2]
PLUGIN = ROOT / "plugins" / "facefem_paraview.py"
SHIM = ROOT / "plugins" / "pv511_shim"

HEADER = """
import json, sys
from paraview.simple import *
from paraview import servermanager
from vtkmodules.vtkIOXML import vtkXMLImageDataWriter, vtkXMLPolyDataWriter
LoadPlugin(sys.argv[1], ns=globals())
out = {}

def save(proxy, path, port=0):
    data = servermanager.Fetch(proxy, idx=port)
    w = vtkXMLPolyDataWriter() if data.IsA("vtkPolyData") else vtkXMLImageDataWriter()
    w.SetFileName(path)
    w.SetInputData(data)
    w.Write()
"""


def pvpython() -> str:
    exe = shutil.which("pvpython")
    require("ParaView 5.11 (pvpython; Debian package paraview)", exe is not None)
    return exe


def run_script(script: str, tmp_path: Path, *args, xvfb: bool = False,
               allow_errors: bool = False) -> tuple[dict, str]:
    """Run ``script`` in pvpython with the plugin and ``args``: its RESULT dict and output.

    With ``xvfb`` it runs under ``xvfb-run -a`` (ParaView 5.11 has no EGL: rendering
    needs an X server); otherwise with ``--force-offscreen-rendering`` (no rendering).
    An ``ERR|`` line fails unless ``allow_errors`` (exceptions inside RequestData do not
    change pvpython's exit code).
    """
    exe = pvpython()
    path = tmp_path / "script.py"
    path.write_text(script)
    env = {**os.environ, "PYTHONPATH": str(SHIM)}
    cmd = [exe, "--force-offscreen-rendering", str(path), str(PLUGIN), *map(str, args)]
    if xvfb:
        xr = shutil.which("xvfb-run")
        require("xvfb-run (Debian package xvfb) for ParaView's rendering", xr is not None)
        cmd = [xr, "-a", exe, str(path), str(PLUGIN), *map(str, args)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    text = proc.stdout + proc.stderr
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT")]
    assert proc.returncode == 0 and lines, text
    if not allow_errors:
        assert "ERR|" not in text, text
    return json.loads(lines[0][len("RESULT"):]), proc.stderr
