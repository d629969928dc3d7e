"""Effects written in Python: registered through the Effect contract, rendered like built-ins."""

import subprocess
import textwrap

import numpy as np
import pytest

import ptm
from conftest import FIXTURES, read_png

MAP = FIXTURES / "ptmfitter-8x5" / "reference_8x5.ptm"


@ptm.effect(
    name="py-slope",
    description="n · l as grey, times a gain.",
    params=[ptm.Param.float("gain", 0.0, 4.0, 1.0), ptm.Param.choice("tint", ["grey", "red"])],
)
def slope(frame: ptm.Frame):
    shade = frame.normals() @ np.array(frame.light, np.float32)
    grey = frame.params["gain"] * 255.0 * shade
    if frame.params["tint"] == "red":
        return np.stack([grey, np.zeros_like(grey), np.zeros_like(grey)], axis=-1)
    return grey


def test_a_python_effect_renders_through_the_contract():
    m = ptm.open(MAP)
    light = (0.5, 0.5)
    want = np.clip(np.floor(0.8 * 255.0 * (m.normals() @ np.array(ptm.light(light), np.float32)) + 0.5), 0, 255)
    assert 20 < want.mean() < 235  # a picture, neither black nor white
    rgba = m.render(light, "py-slope", gain=0.8)
    assert rgba.shape == (5, 8, 4)
    assert np.array_equal(rgba[..., 0], want.astype(np.uint8))
    assert np.array_equal(rgba[..., 0], rgba[..., 2]) and (rgba[..., 3] == 255).all()
    red = m.render(light, "py-slope", tint="red")
    assert (red[..., 1] == 0).all() and red[..., 0].any()
    # The frame's region and step reach the function.
    assert np.array_equal(m.render(light, "py-slope", gain=0.8, step=2), rgba[::2, ::2])
    frames = m.render_many([light, light], "py-slope", gain=0.8)
    assert np.array_equal(frames[1], rgba)


def test_it_is_listed_and_its_parameters_are_checked():
    listed = {e["name"]: e for e in ptm.effects()}["py-slope"]
    assert listed["description"] == "n · l as grey, times a gain."
    assert [p["name"] for p in listed["params"]] == ["gain", "tint"]
    with pytest.raises(ptm.EffectError, match="must be 0 to 4"):
        ptm.open(MAP).render((0, 0), "py-slope", gain=9)
    with pytest.raises(ptm.EffectError, match="grey, red"):
        ptm.open(MAP).render((0, 0), "py-slope", tint="blue")


def test_frame_arrays_match_the_maps():
    seen = {}

    @ptm.effect(name="py-probe")
    def probe(frame):
        seen["coefficients"] = frame.coefficients()
        seen["relit"] = frame.relit()
        seen["albedo"] = frame.albedo()
        seen["region"] = frame.region
        return frame.relit()

    m = ptm.open(MAP)
    rgba = m.render((0.5, 0.2), "py-probe", region=(1, 1, 6, 4), step=2)
    assert seen["region"] == (1, 1, 6, 4, 2)
    assert np.array_equal(seen["coefficients"], m.coefficients()[1:5:2, 1:7:2])
    if seen["albedo"] is not None:
        assert np.array_equal(seen["albedo"], m.albedo()[1:5:2, 1:7:2])
    # The reference formula, rounded, is what the directional effect renders.
    assert np.abs(rgba[..., :3].astype(int) - m.render((0.5, 0.2))[1:5:2, 1:7:2, :3]).max() <= 1


def test_failures_raise_effect_errors_with_the_python_message():
    @ptm.effect(name="py-broken")
    def broken(frame):
        raise ZeroDivisionError("the idea did not work")

    @ptm.effect(name="py-wrong-shape")
    def wrong_shape(frame):
        return np.zeros((2, 2))

    m = ptm.open(MAP)
    with pytest.raises(ptm.EffectError, match="(?s)py-broken.*line [0-9]+, in broken.*the idea did not work"):
        m.render((0, 0), "py-broken")
    with pytest.raises(ptm.EffectError, match=r"(?s)shape \[2, 2\].*\(5, 8\)"):
        m.render((0, 0), "py-wrong-shape")


def test_redefining_replaces_and_builtin_names_are_refused():
    @ptm.effect(name="py-again")
    def first(frame):
        return np.full(frame.shape, 10.0)

    @ptm.effect(name="py-again")
    def second(frame):
        return np.full(frame.shape, 20.0)

    assert (ptm.open(MAP).render((0, 0), "py-again")[..., 0] == 20).all()
    assert [e["name"] for e in ptm.effects()].count("py-again") == 1
    with pytest.raises(ptm.EffectError, match="registered already"):
        ptm.effect(name="directional")(second)
    with pytest.raises(ValueError, match="the default 2 must be 0 to 1"):
        ptm.Param.float("g", 0.0, 1.0, 2.0)
    with pytest.raises(ValueError, match="not one of"):
        ptm.Param.choice("c", ["a", "b"], default="z")


def test_the_cli_renders_a_python_effect_file(tmp_path):
    import os

    binary = os.environ.get("PTM_PYTHON_BINARY")
    if not binary:
        pytest.skip("no ptm built with the `python` feature (scripts/python-test.sh sets PTM_PYTHON_BINARY)")
    script = tmp_path / "slope.py"
    script.write_text(
        textwrap.dedent(
            """
            import numpy as np
            import ptm

            @ptm.effect(name="file-slope", params=[ptm.Param.float("gain", 0.0, 4.0, 1.0)])
            def slope(frame):
                return frame.params["gain"] * 255.0 * (frame.normals() @ np.array(frame.light, np.float32))
            """
        )
    )
    out = tmp_path / "out.png"
    subprocess.run(
        [binary, "render", str(MAP), "--python-effect", str(script), "--effect", "file-slope",
         "--light", "0.5,0.5", "--param", "gain=0.8", "-o", str(out)],
        check=True,
        capture_output=True,
    )
    assert np.array_equal(read_png(out), ptm.open(MAP).render((0.5, 0.5), "py-slope", gain=0.8))


EXAMPLE = FIXTURES.parent.parent / "ptm-python" / "examples" / "red_slope.py"


def python_binary(variable: str) -> str:
    import os

    binary = os.environ.get(variable)
    if not binary:
        pytest.skip(f"no binary built with the `python` feature (scripts/python-test.sh sets {variable})")
    return binary


@pytest.fixture
def red_slope():
    """The example's effect registered here too (defining it again replaces it)."""
    exec(compile(EXAMPLE.read_text(), str(EXAMPLE), "exec"), {"__name__": "red_slope"})
    return "red-slope"


def test_the_example_effect_file_renders_in_the_cli_as_in_python(tmp_path, red_slope):
    out = tmp_path / "out.png"
    subprocess.run(
        [python_binary("PTM_PYTHON_BINARY"), "render", str(MAP), "--python-effect", str(EXAMPLE),
         "--effect", "red-slope", "--param", "gain=0.8", "--light", "0.5,0.5", "-o", str(out)],
        check=True,
        capture_output=True,
    )
    want = ptm.open(MAP).render((0.5, 0.5), red_slope, gain=0.8)
    assert want[..., 0].any() and not want[..., 1:3].any()
    assert np.array_equal(read_png(out), want)


def test_the_viewer_shows_a_python_effect_file(tmp_path, red_slope):
    import os

    viewer = python_binary("PTM_PYTHON_VIEWER")
    shot = tmp_path / "viewer.png"
    # The viewer's preferences go to the test's directory, not the user's.
    env = dict(os.environ, HOME=str(tmp_path), XDG_CONFIG_HOME=str(tmp_path / "config"))
    env.setdefault("WGPU_BACKEND", "gl")
    env.setdefault("LIBGL_ALWAYS_SOFTWARE", "1")
    subprocess.run(
        ["timeout", "300", "xvfb-run", "-a", "-s", "-screen 0 1280x800x24", viewer, str(MAP),
         "--python-effect", str(EXAMPLE), "--effect", "red-slope", "--param", "gain=0.8",
         "--light", "0.5,0.5", "--size", "800x500", "--no-restore", "--screenshot", str(shot)],
        check=True,
        env=env,
        capture_output=True,
    )
    pixels = read_png(shot)
    rows, columns = pixels.shape[:2]
    centre = pixels[rows // 2, columns // 2, :3].astype(int)
    # The map fills the image area, the centre of the window: red only, as the effect renders
    # it (one of the reds of the same effect rendered here, give or take the display's
    # filtering), not the directional relighting's colours.
    want = ptm.open(MAP).render((0.5, 0.5), red_slope, gain=0.8)
    assert centre[1] <= 2 and centre[2] <= 2, f"centre {centre} is not the effect's red"
    reds = want[..., 0].astype(int)
    assert reds.min() - 2 <= centre[0] <= reds.max() + 2 and centre[0] > 0, f"centre {centre}, reds {reds}"


def test_the_viewer_names_a_python_effect_file_that_cannot_be_read(tmp_path):
    viewer = python_binary("PTM_PYTHON_VIEWER")
    missing = tmp_path / "missing.py"
    done = subprocess.run([viewer, str(MAP), "--python-effect", str(missing), "--no-restore"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode != 0
    assert "missing.py" in done.stderr and "cannot read" in done.stderr
