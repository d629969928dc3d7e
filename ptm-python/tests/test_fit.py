"""Fitting: from a light file, from arrays, from image paths; the report; the CLI's result."""

import subprocess

import numpy as np
import pytest

import ptm
from conftest import FIXTURES, read_png

LIGHTS = FIXTURES / "ptmfitter-8x5" / "reference_8x5.lp"


def test_read_lights_gives_paths_and_unit_directions():
    paths, directions = ptm.read_lights(LIGHTS)
    assert len(paths) == 12 and directions.shape == (12, 3) and directions.dtype == np.float64
    assert all(p.endswith(".jpg") for p in paths)
    np.testing.assert_allclose(np.linalg.norm(directions, axis=1), 1.0, atol=1e-3)


def test_fit_from_a_light_file_equals_ptm_fit(cli, tmp_path):
    m = ptm.fit(LIGHTS)
    assert (m.width, m.height, m.basis, m.layout) == (8, 5, "ptm", "LRGB")
    out = tmp_path / "cli.ptm"
    subprocess.run([str(cli), "fit", str(LIGHTS), "-o", str(out), "--no-report"], check=True, capture_output=True)
    cli_map = ptm.open(out)
    assert np.array_equal(cli_map.planes(), m.planes())
    assert np.array_equal(cli_map.albedo(), m.albedo())
    report = m.fit_report
    assert report is not None and len(report["images"]) == 12 and report["held_out"] is None
    assert report["fitted"]["images"] == 12 and 20 < report["fitted"]["psnr"] < 80
    assert report["condition"] > 1


def test_fit_from_arrays_and_from_paths_equals_the_light_file():
    paths, directions = ptm.read_lights(LIGHTS)
    photos = np.stack([read_png(p)[..., :3] for p in paths])
    from_file = ptm.fit(LIGHTS, report=False)
    assert from_file.fit_report is None
    for photos_arg in (photos, paths):
        m = ptm.fit(photos_arg, directions, held_out=[3])
        report = m.fit_report
        assert report["held_out"]["images"] == 1 and report["images"][3]["held_out"]
        assert report["held_out"]["rmse"] >= report["fitted"]["rmse"] * 0.5
    # Paths are decoded by the same decoder as the light file's images: the same bytes.
    assert np.array_equal(ptm.fit(paths, directions, report=False).planes(), from_file.planes())
    # Pillow's JPEG decoder rounds a little differently from the Rust one: close, not equal.
    m = ptm.fit(photos, directions, report=False)
    assert np.abs(m.planes().astype(int) - from_file.planes()).mean() < 3


def test_hsh_and_rgb_fits():
    m = ptm.fit(LIGHTS, basis="hsh2", layout="RGB")
    assert (m.basis, m.layout, m.channels, m.terms) == ("hsh2", "RGB", 3, 4)


def test_fit_errors_are_clear():
    paths, directions = ptm.read_lights(LIGHTS)
    photos = np.zeros((3, 2, 2, 3), np.uint8)
    with pytest.raises(ptm.FitError, match="needs at least"):
        ptm.fit(photos, directions[:3])
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        ptm.fit(photos, directions)
    with pytest.raises(ValueError, match="give no lights"):
        ptm.fit(LIGHTS, directions)
    with pytest.raises(ptm.FitError, match="missing.jpg"):
        ptm.fit(["missing.jpg"] * 12, directions)
