"""The example script runs as a new user would run it and writes a figure that is a picture."""

import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, read_png


def test_light_sweep_example_writes_a_figure(tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "sweep.png"
    script = ROOT / "ptm-python" / "examples" / "light_sweep.py"
    subprocess.run([sys.executable, str(script), "-o", str(out)], check=True, capture_output=True)
    pixels = read_png(out)
    assert pixels.shape[0] > 200 and pixels.shape[1] > 600
    # A figure with frames and a curve, not a blank page.
    assert len(np.unique(pixels.reshape(-1, 4), axis=0)) > 50
