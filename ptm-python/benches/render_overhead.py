"""The binding's overhead: `Map.render` against the same render in Rust (`ptm render`'s code
path: prepare the effect, render one full frame into a new buffer), on one map, excluding process
start, reading and PNG encoding on both sides.

    python ptm-python/benches/render_overhead.py [--side 4096] [--runs 15] [--effect directional]

Writes a SIDE × SIDE LRGB map of noise (made with ptm.from_coefficients) to target/, runs the
Rust example `render_time` (release) on it, then times Map.render the same way, and prints both
medians and their ratio. The machine's load changes the figures: run it idle for numbers to keep.
"""

import argparse
import os
import pathlib
import re
import subprocess
import time

import numpy as np

import ptm

ROOT = pathlib.Path(__file__).resolve().parents[2]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--side", type=int, default=4096)
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--effect", default="directional")
    args = parser.parse_args()

    path = ROOT / "target" / f"bench-{args.side}.ptm"
    if not path.exists():
        rng = np.random.default_rng(7)
        side = args.side
        coefficients = rng.normal(0, 40, size=(side, side, 1, 6)).astype(np.float32)
        coefficients[..., 5] += 128
        albedo = rng.integers(0, 256, size=(side, side, 3), dtype=np.uint8)
        ptm.from_coefficients(coefficients, albedo=albedo).save(path, format="LRGB")

    rust = subprocess.run(
        ["cargo", "run", "--quiet", "--release", "-p", "ptm-python", "--example", "render_time", "--",
         str(path), str(args.runs), args.effect],
        cwd=ROOT, check=True, capture_output=True, text=True,
    ).stdout.strip()
    rust_median = float(re.search(r"median ([0-9.]+) ms", rust).group(1))

    m = ptm.open(path)
    times = []
    for run in range(args.runs + 1):
        t = time.perf_counter()
        rgba = m.render((0.3, 0.5), args.effect)
        ms = (time.perf_counter() - t) * 1e3
        if run > 0:
            times.append(ms)
    del rgba
    times.sort()
    python_median = times[len(times) // 2]
    print(f"{args.side}² {args.effect}, load average {os.getloadavg()[0]:.2f}")
    print(rust)
    print(f"python {len(times)} runs: median {python_median:.2f} ms, range {times[0]:.2f}–{times[-1]:.2f} ms")
    print(f"Map.render / Rust: {python_median / rust_median:.3f}")


if __name__ == "__main__":
    main()
