"""Shared fixtures of the ptm Python tests: the repository's fixture files and the `ptm` binary."""

import os
import pathlib
import subprocess

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "tests" / "fixtures"
PTM_FIXTURES = sorted(FIXTURES.glob("*/*.ptm"))


def ptm_binary() -> pathlib.Path:
    """The `ptm` CLI: $PTM_BINARY (scripts/python-test.sh builds it), else built with cargo."""
    given = os.environ.get("PTM_BINARY")
    if given:
        return pathlib.Path(given)
    subprocess.run(["cargo", "build", "--quiet", "--workspace", "--bin", "ptm"], cwd=ROOT, check=True)
    return ROOT / "target" / "debug" / "ptm"


@pytest.fixture(scope="session")
def cli() -> pathlib.Path:
    return ptm_binary()


def read_png(path: pathlib.Path) -> np.ndarray:
    """The pixels of a PNG as (rows, columns, channels) uint8."""
    from PIL import Image

    with Image.open(path) as image:
        return np.asarray(image.convert("RGBA"))


def parse_raw_ptm(path: pathlib.Path):
    """An independent reading of an uncompressed PTM_1.2 LRGB or RGB file (the format's own
    description: a text header, then rows bottom-up): returns (format, width, height, scale,
    bias, coefficient bytes (H, W, channels, 6), colour bytes (H, W, 3) or None)."""
    data = path.read_bytes()
    lines, at = [], 0
    while len(lines) < 2 or sum(len(l.split()) for l in lines[2:]) < 14:
        end = data.index(b"\n", at)
        lines.append(data[at:end].decode())
        at = end + 1
    fmt = lines[1].strip()
    numbers = " ".join(lines[2:]).split()
    width, height = int(numbers[0]), int(numbers[1])
    scale = np.array([float(v) for v in numbers[2:8]], dtype=np.float32)
    bias = np.array([float(v) for v in numbers[8:14]], dtype=np.float32)
    body = np.frombuffer(data, dtype=np.uint8, offset=at)
    pixels = width * height
    if fmt == "PTM_FORMAT_LRGB":
        coefficients = body[: pixels * 6].reshape(height, width, 1, 6)
        colour = body[pixels * 6 : pixels * 9].reshape(height, width, 3)[::-1]
    elif fmt == "PTM_FORMAT_RGB":
        coefficients = body[: pixels * 18].reshape(3, height, width, 6).transpose(1, 2, 0, 3)
        colour = None
    else:
        raise ValueError(fmt)
    return fmt, width, height, scale, bias, coefficients[::-1], colour
