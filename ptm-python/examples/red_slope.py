"""A lighting effect written in Python: how directly each pixel faces the light (n · l, from the
map's normals), in red, times a gain. The same file works in a notebook, the CLI and the viewer:

    import ptm; exec(open("ptm-python/examples/red_slope.py").read())
    ptm.open("scan.ptm").render((0.3, 0.5), "red-slope", gain=1.5)

    ptm render scan.ptm --python-effect ptm-python/examples/red_slope.py --effect red-slope \\
        --param gain=1.5 --light 0.3,0.5 -o out.png
    ptm-viewer scan.ptm --python-effect ptm-python/examples/red_slope.py --effect red-slope

(`ptm` and `ptm-viewer` built with the cargo feature `python`, docs/python.md.) The function
gets the frame's region of the map (normals, coefficients, the reference relighting) as numpy
arrays and returns the frame's colours on the 0..255 scale.
"""

import numpy as np

import ptm


@ptm.effect(
    name="red-slope",
    description="How directly each pixel faces the light (n · l), in red, times a gain.",
    params=[ptm.Param.float("gain", 0.0, 4.0, 1.0)],
)
def red_slope(frame: ptm.Frame) -> np.ndarray:
    shade = frame.params["gain"] * 255.0 * (frame.normals() @ np.array(frame.light, np.float32))
    zero = np.zeros_like(shade)
    return np.stack([shade, zero, zero], axis=-1)
