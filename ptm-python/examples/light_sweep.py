"""A light sweep, notebook style: open a map, relight it under a circle of lights, plot the
frames and how one pixel's brightness follows the light, and write the figure as a PNG.

    python ptm-python/examples/light_sweep.py [MAP] [-o sweep.png] [--effect NAME]

MAP defaults to the repository's 8 × 5 fixture fitted by HP's PTMfitter.
"""

import argparse
import pathlib

import matplotlib

matplotlib.use("Agg")  # no display needed
import matplotlib.pyplot as plt
import numpy as np

import ptm

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEFAULT_MAP = ROOT / "tests" / "fixtures" / "ptmfitter-8x5" / "reference_8x5.ptm"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("map", nargs="?", default=DEFAULT_MAP, type=pathlib.Path)
    parser.add_argument("-o", "--output", default=pathlib.Path("sweep.png"), type=pathlib.Path)
    parser.add_argument("--effect", default="directional")
    parser.add_argument("--frames", default=8, type=int)
    args = parser.parse_args()

    # %% Open: the reader is chosen by the file's header.
    m = ptm.open(args.map)
    print(m, "scale", np.round(m.scale, 4), "bias", m.bias)

    # %% A circle of lights at 30° elevation, rendered in one call (the effect is prepared once).
    azimuths = np.linspace(0, 2 * np.pi, args.frames, endpoint=False)
    radius = np.cos(np.radians(30))
    lights = np.stack([radius * np.cos(azimuths), radius * np.sin(azimuths)], axis=1)
    frames = m.render_many(lights, args.effect)  # (frames, H, W, 4) uint8

    # %% One pixel's brightness over a fine sweep, from the reference formula.
    fine = np.linspace(0, 2 * np.pi, 90)
    x, y = m.width // 2, m.height // 2
    brightness = [np.mean(m.evaluate(x, y, (radius * np.cos(a), radius * np.sin(a)))) for a in fine]

    # %% Plot: the frames on top, the curve below.
    fig = plt.figure(figsize=(2.0 * args.frames, 5.5), constrained_layout=True)
    grid = fig.add_gridspec(2, args.frames, height_ratios=[1, 1.2])
    for i, (frame, azimuth) in enumerate(zip(frames, azimuths)):
        ax = fig.add_subplot(grid[0, i])
        ax.imshow(frame[..., :3], interpolation="nearest")
        ax.set_title(f"{np.degrees(azimuth):.0f}°", fontsize=9)
        ax.axis("off")
    curve = fig.add_subplot(grid[1, :])
    curve.plot(np.degrees(fine), brightness, label=f"pixel ({x}, {y})")
    curve.scatter(np.degrees(azimuths), frames[:, y, x, :3].mean(axis=1), color="C1", zorder=3, label="rendered frames")
    curve.set_xlabel("light azimuth (degrees), elevation 30°")
    curve.set_ylabel("mean RGB (0–255)")
    curve.legend()
    fig.suptitle(f"{args.map.name}: {args.effect} light sweep")
    fig.savefig(args.output, dpi=80)
    print("wrote", args.output)


if __name__ == "__main__":
    main()
