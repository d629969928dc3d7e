"""Rendering: Map.render against the CLI's PNG, render_many, parameters, effects, plugins."""

import pathlib
import subprocess

import numpy as np
import pytest

import ptm
from conftest import PTM_FIXTURES, ROOT, read_png

CASES = [
    ("directional", (0.3, 0.5), {}),
    ("directional", (-0.6, -0.2), {}),
    ("specular", (0.3, 0.5), {"exponent": 40}),
    ("diffuse-gain", (0.1, -0.7), {}),
    ("normals", (0.0, 0.0), {}),
    ("image-usm", (0.4, 0.1), {}),
]


@pytest.mark.parametrize("path", PTM_FIXTURES, ids=lambda p: p.name)
@pytest.mark.parametrize("effect,light,params", CASES, ids=[f"{c[0]}{c[1]}" for c in CASES])
def test_render_equals_the_cli_png(cli, tmp_path, path, effect, light, params):
    out = tmp_path / "cli.png"
    args = [str(cli), "render", str(path), "--light", f"{light[0]},{light[1]}", "--effect", effect, "-o", str(out)]
    for key, value in params.items():
        args += ["--param", f"{key}={value}"]
    subprocess.run(args, check=True, capture_output=True)
    rgba = ptm.open(path).render(light, effect, **params)
    assert rgba.dtype == np.uint8 and rgba.shape == (5, 8, 4)
    assert np.array_equal(rgba, read_png(out))


def test_render_many_equals_single_renders():
    m = ptm.open(PTM_FIXTURES[0])
    lights = np.array([[0.0, 0.0], [0.5, 0.1], [-0.3, 0.6]])
    frames = m.render_many(lights, "specular", exponent=20)
    assert frames.shape == (3, 5, 8, 4)
    for frame, light in zip(frames, lights):
        assert np.array_equal(frame, m.render(tuple(light), "specular", exponent=20))


def test_regions_and_steps_sample_the_full_render():
    m = ptm.open(PTM_FIXTURES[0])
    full = m.render((0.2, 0.3))
    assert np.array_equal(m.render((0.2, 0.3), region=(2, 1, 5, 3)), full[1:4, 2:7])
    assert np.array_equal(m.render((0.2, 0.3), step=2), full[::2, ::2])
    with pytest.raises(ptm.EffectError, match="not inside"):
        m.render(region=(6, 0, 5, 5))


def test_a_direction_is_a_light():
    m = ptm.open(PTM_FIXTURES[0])
    lu, lv, lw = ptm.light((1.0, 2.0, 2.0))
    assert np.allclose((lu, lv, lw), (1 / 3, 2 / 3, 2 / 3), atol=1e-6)
    assert np.array_equal(m.render((1.0, 2.0, 2.0)), m.render((lu, lv)))
    with pytest.raises(ValueError, match="unit circle"):
        m.render((0.9, 0.9))


def test_parameters_are_checked_with_the_rust_messages():
    m = ptm.open(PTM_FIXTURES[0])
    with pytest.raises(ptm.EffectError, match="no parameter 'exponnent'.*exponent"):
        m.render((0, 0), "specular", exponnent=3)
    with pytest.raises(ptm.EffectError, match="parameter 'exponent' of effect 'specular' must be"):
        m.render((0, 0), "specular", exponent=1e9)
    with pytest.raises(ptm.EffectError, match="unknown effect 'glow'.*directional"):
        m.render((0, 0), "glow")
    # Text is parsed as on the command line.
    assert np.array_equal(m.render((0, 0), "specular", exponent="40"), m.render((0, 0), "specular", exponent=40))


def test_effects_lists_every_builtin_with_descriptors(cli):
    listed = {e["name"]: e for e in ptm.effects()}
    cli_text = subprocess.run([str(cli), "effects"], check=True, capture_output=True, text=True).stdout
    cli_names = {line.split(" — ")[0] for line in cli_text.splitlines() if " — " in line and not line[0].isspace()}
    # Every effect of the CLI is listed (the Python effects of other tests come on top).
    assert "directional" in cli_names and cli_names <= set(listed)
    specular = listed["specular"]
    exponent = next(p for p in specular["params"] if p["name"] == "exponent")
    assert exponent["kind"] == "float" and exponent["min"] < exponent["default"] <= exponent["max"]
    assert listed["directional"]["follows_light"] is True


def _plugin(name: str) -> pathlib.Path:
    return ROOT / "target" / "debug" / f"lib{name}.so"


def test_load_plugin_registers_its_effects_or_raises():
    cavity = _plugin("ptm_plugin_cavity")
    if not cavity.exists():
        pytest.skip("the example plugins are not built (cargo build --workspace builds them)")
    names = ptm.load_plugin(cavity)
    assert names and all(n in [e["name"] for e in ptm.effects()] for n in names)
    rgba = ptm.open(PTM_FIXTURES[0]).render((0.2, 0.2), names[0])
    assert rgba.shape == (5, 8, 4)
    with pytest.raises(ptm.PluginError, match="registered already"):
        ptm.load_plugin(cavity)
    with pytest.raises(ptm.PluginError, match="not a ptm effect plugin|cannot load"):
        ptm.load_plugin(_plugin("ptm_fixture_not_a_plugin"))
