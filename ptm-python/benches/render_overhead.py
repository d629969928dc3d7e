"""The binding's overhead: `Map.render` against the same render through the Rust library and
against the `ptm` CLI, on one SIDE × SIDE LRGB map, interleaved run by run so that the
machine's load falls on every side alike.

    python ptm-python/benches/render_overhead.py [--side 4096] [--runs 15] [--effect directional]
                                                  [--ptm target/release/ptm]

Each run times, in turn:

- python: `Map.render(light, effect)` called from Python (the arguments converted, the effect
  prepared, one frame rendered with the GIL released, the numpy array made around the buffer);
- timed: `Map._render_timed(light, effect)`, the same code, which also returns the seconds
  spent in Rust from the effect's look-up to the rendered buffer (`ptm render`'s code path):
  the call's time around it less those seconds is what the binding adds, measured within one
  call, so the machine's load does not blur it (ratio call / rust, per call);
- cli: `ptm bench MAP --only EFFECT` in a process of its own, the CLI's code: its median frame
  plus its preparation (ratio python / cli);
- command: `ptm render MAP --effect EFFECT -o OUT.png` less `ptm info MAP` (start-up and reading
  the map as `ptm render` reads it): the frame plus PNG encoding and writing, for reference.

Builds nothing: install the release wheel first (`pip install ./ptm-python`) and build the CLI
with `cargo build --release --workspace --bin ptm`. The map is written once to target/.
"""

import argparse
import os
import pathlib
import subprocess
import tempfile
import time

import numpy as np

import ptm

ROOT = pathlib.Path(__file__).resolve().parents[2]
LIGHT = (0.3, 0.5)


def make_map(path: pathlib.Path, side: int) -> None:
    """A side × side LRGB map of random bytes (as `ptm bench` makes its own), saved as PTM."""
    rng = np.random.default_rng(7)
    coefficients = rng.integers(0, 256, size=(side, side, 1, 6), dtype=np.uint8).astype(np.float32)
    albedo = rng.integers(0, 256, size=(side, side, 3), dtype=np.uint8)
    ptm.from_coefficients(coefficients, layout="LRGB", albedo=albedo).save(path, format="LRGB")


def wall(command: list) -> float:
    """Seconds a command takes, start to exit."""
    t = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def cli_frame(binary: pathlib.Path, path: pathlib.Path, effect: str) -> float:
    """`ptm bench`'s median frame plus preparation of `effect` on `path`, in seconds."""
    out = subprocess.run(
        [str(binary), "bench", str(path), "--only", effect, "--seconds", "0.5"],
        check=True, capture_output=True, text=True,
    ).stdout
    for line in out.splitlines():
        fields = line.split()
        if fields and fields[0] == effect:
            # effect, Mpixel/s, ms/frame, × baseline, [× directional], prepare ms
            return (float(fields[2]) + float(fields[-1])) / 1e3
    raise RuntimeError(f"no row for {effect} in ptm bench's output:\n{out}")


def summary(name: str, seconds: list) -> float:
    ms = sorted(s * 1e3 for s in seconds)
    median = ms[len(ms) // 2]
    print(f"{name:>8}: median {median:8.2f} ms, range {ms[0]:8.2f}–{ms[-1]:8.2f} ms ({len(ms)} runs)")
    return median


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--side", type=int, default=4096)
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--effect", default="directional")
    parser.add_argument("--ptm", type=pathlib.Path, default=ROOT / "target" / "release" / "ptm")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error("--runs must be at least 1")

    path = ROOT / "target" / f"bench-{args.side}.ptm"
    if not path.exists():
        make_map(path, args.side)
    m = ptm.open(path)
    # Warm-up: lazy data (normals for the effects that use them), page cache, thread pool.
    m.render(LIGHT, args.effect)

    times = {"python": [], "call": [], "rust": [], "cli": [], "command": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = pathlib.Path(tmp) / "out.png"
        render = [str(args.ptm), "render", str(path), "--effect", args.effect,
                  "--light", f"{LIGHT[0]},{LIGHT[1]}", "-o", str(out)]
        for _ in range(args.runs):
            t = time.perf_counter()
            rgba = m.render(LIGHT, args.effect)
            times["python"].append(time.perf_counter() - t)
            del rgba
            t = time.perf_counter()
            rgba, rust = m._render_timed(LIGHT, args.effect)
            times["call"].append(time.perf_counter() - t)
            times["rust"].append(rust)
            del rgba
            times["cli"].append(cli_frame(args.ptm, path, args.effect))
            out.unlink(missing_ok=True)
            rendered = wall(render)
            times["command"].append(rendered - wall([str(args.ptm), "info", str(path)]))

    load = os.getloadavg()
    print(f"{args.side}² LRGB, effect {args.effect}, {os.cpu_count()} cores, "
          f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    python = summary("python", times["python"])
    summary("call", times["call"])
    rust = summary("rust", times["rust"])
    cli = summary("cli", times["cli"])
    command = summary("command", times["command"])
    added = sorted((c - r) * 1e3 for c, r in zip(times["call"], times["rust"]))
    ratios = sorted(c / r for c, r in zip(times["call"], times["rust"]))
    print(f"the binding adds (call − rust, per call): median {added[len(added) // 2]:.3f} ms, "
          f"range {added[0]:.3f}–{added[-1]:.3f} ms")
    print(f"per call, call / rust: median {ratios[len(ratios) // 2]:.4f}, range {ratios[0]:.4f}–{ratios[-1]:.4f}")
    print(f"medians: Map.render / rust {python / rust:.3f}, Map.render / ptm bench frame+prepare "
          f"{python / cli:.3f}, Map.render / ptm render less reading (with PNG encoding) {python / command:.3f}")


if __name__ == "__main__":
    main()
