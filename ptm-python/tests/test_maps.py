"""Maps: opening every fixture, the data as arrays, building maps from numpy, saving, errors."""

import numpy as np
import pytest

import ptm
from conftest import FIXTURES, PTM_FIXTURES, parse_raw_ptm

RAW = [FIXTURES / "encoded-8x5" / "LRGB.ptm", FIXTURES / "encoded-8x5" / "RGB.ptm"]


@pytest.mark.parametrize("path", PTM_FIXTURES, ids=lambda p: p.name)
def test_every_fixture_opens_with_consistent_arrays(path):
    m = ptm.open(path)
    assert (m.width, m.height) == (8, 5)
    assert m.basis == "ptm" and m.terms == 6
    c = m.coefficients()
    assert c.dtype == np.float32 and c.shape == (5, 8, m.channels, 6)
    planes = m.planes()
    assert planes.dtype == np.uint8 and planes.shape == (m.channels * 6, 5, 8)
    # The values are the bytes through the file's scale and bias: value = (byte − bias)·scale.
    scale, bias = np.array(m.scale, np.float32), np.array(m.bias, np.float32)
    bytes_ = planes.reshape(m.channels, 6, 5, 8).transpose(2, 3, 0, 1).astype(np.float32)
    np.testing.assert_allclose(c, (bytes_ - bias) * scale, rtol=0, atol=1e-4)
    n = m.normals()
    assert n.shape == (5, 8, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=2), 1.0, atol=1e-3)
    assert (n[..., 2] >= 0).all()
    albedo = m.albedo()
    assert (albedo is not None) == (m.layout == "LRGB")


@pytest.mark.parametrize("path", RAW, ids=lambda p: p.name)
def test_coefficients_equal_the_files_within_quantisation(path):
    fmt, width, height, scale, bias, raw, colour = parse_raw_ptm(path)
    m = ptm.open(path)
    assert m.format == fmt and (m.width, m.height) == (width, height)
    np.testing.assert_allclose(m.scale, scale, rtol=1e-6)
    np.testing.assert_allclose(m.bias, bias, rtol=1e-6)
    want = (raw.astype(np.float32) - bias) * scale
    # Within a tenth of the finest quantisation step (they are the same bytes).
    assert np.abs(m.coefficients() - want).max() <= 0.1 * scale.min()
    assert np.array_equal(m.planes(), raw.transpose(2, 3, 0, 1).reshape(-1, height, width))
    if colour is not None:
        assert np.array_equal(m.albedo(), colour)


def test_planes_are_one_read_only_array_shared_by_every_call():
    m = ptm.open(RAW[1])
    first, second = m.planes(), m.planes()
    assert first is not second and np.shares_memory(first, second)
    assert not first.flags.writeable
    with pytest.raises(ValueError):
        first[0, 0, 0] = 1
    with pytest.raises(ValueError):
        second.setflags(write=True)
    # The view keeps the bytes alive without the Map.
    want = np.array(first)
    del m
    assert np.array_equal(second, want)
    # A copy is writable and leaves the map's bytes as they were.
    m = ptm.open(RAW[1])
    copy = np.array(m.planes())
    copy[:] = 0
    assert np.array_equal(m.planes(), want)


def test_a_numpy_written_map_round_trips(tmp_path):
    rng = np.random.default_rng(5)
    coefficients = rng.uniform(-60, 200, size=(6, 9, 3, 6)).astype(np.float32)
    m = ptm.from_coefficients(coefficients, basis="ptm")
    assert (m.width, m.height, m.layout, m.format) == (9, 6, "RGB", "numpy")
    got = m.coefficients()
    steps = np.array(m.scale, np.float32)
    assert (np.abs(got - coefficients) <= steps / 2 + 1e-4).all()
    for fmt in ["RGB", "LRGB"]:
        if fmt == "LRGB":
            albedo = rng.integers(0, 256, size=(6, 9, 3), dtype=np.uint8)
            m = ptm.from_coefficients(coefficients[:, :, :1], albedo=albedo)
            assert m.layout == "LRGB" and np.array_equal(m.albedo(), albedo)
        path = tmp_path / f"{fmt}.ptm"
        m.save(path, format=fmt)
        again = ptm.open(path)
        assert again.layout == fmt
        assert np.array_equal(again.planes(), m.planes())
        np.testing.assert_allclose(again.coefficients(), m.coefficients(), atol=1e-3)
        assert np.array_equal(again.render((0.2, -0.4)), m.render((0.2, -0.4)))


def test_hsh_maps_build_and_save_as_rti(tmp_path):
    rng = np.random.default_rng(2)
    coefficients = rng.uniform(-30, 120, size=(4, 5, 3, 9)).astype(np.float32)
    m = ptm.from_coefficients(coefficients, basis="hsh3")
    assert (m.basis, m.quantisation) == ("hsh3", "unit")
    m.save(tmp_path / "m.rti", format="rti")
    again = ptm.open(tmp_path / "m.rti")
    assert again.basis == "hsh3"
    np.testing.assert_allclose(again.coefficients(), m.coefficients(), atol=0.6)


def test_bad_arrays_raise_model_errors():
    with pytest.raises(ptm.ModelError, match="height, width, channels, terms"):
        ptm.from_coefficients(np.zeros((4, 4, 6)))
    with pytest.raises(ptm.ModelError, match="6 terms"):
        ptm.from_coefficients(np.zeros((4, 4, 3, 9)))
    bad = np.zeros((2, 2, 3, 6), np.float32)
    bad[1, 0, 2, 4] = np.nan
    with pytest.raises(ptm.ModelError, match=r"coefficient 4 of channel 2 at pixel \(0, 1\)"):
        ptm.from_coefficients(bad)
    with pytest.raises(ptm.ModelError, match="albedo"):
        ptm.from_coefficients(np.zeros((2, 2, 1, 6)), layout="LRGB")
    with pytest.raises(ValueError, match="not a basis"):
        ptm.from_coefficients(np.zeros((2, 2, 3, 6)), basis="ptx")


@pytest.mark.parametrize("path", PTM_FIXTURES, ids=lambda p: p.name)
def test_every_truncation_raises_read_error(path, tmp_path):
    data = path.read_bytes()
    cut = tmp_path / "cut.ptm"
    for length in range(len(data)):
        cut.write_bytes(data[:length])
        with pytest.raises(ptm.ReadError) as caught:
            ptm.open(cut)
        assert str(cut) in str(caught.value), (length, str(caught.value))


def test_errors_name_the_file_and_problem(tmp_path):
    missing = tmp_path / "missing.ptm"
    with pytest.raises(ptm.ReadError, match="missing.ptm"):
        ptm.open(missing)
    text = tmp_path / "notes.ptm"
    text.write_text("hello\n")
    with pytest.raises(ptm.ReadError, match="not a supported format"):
        ptm.open(text)
    assert issubclass(ptm.ReadError, ptm.PtmError) and issubclass(ptm.PtmError, Exception)
    m = ptm.open(RAW[1])
    with pytest.raises(ptm.WriteError, match="no writer for format 'XYZ'"):
        m.save(tmp_path / "out.ptm", format="XYZ")
    assert not (tmp_path / "out.ptm").exists()
