#!/usr/bin/env bash
# The real viewer in a real window under Xvfb (docs/viewer.md, "Tests"). First three runs that
# open files, render, save a screenshot of their window and exit on their own; every PNG must
# show the map (not a blank window, not the empty image area):
#   1. a good fixture;
#   2. a bad file, then the good one: the good one is shown;
#   3. the good one, then a bad file: the good one stays on screen (with the error).
# Then one run driven as a user drives it, with real X events from xdotool and screenshots of
# the screen by ImageMagick's `import`: a click on the image moves the light, F1 shows the help
# overlay, Escape closes it, `+` zooms, Ctrl+Q quits; each screenshot must differ from the one
# before as the event demands.
set -euo pipefail
cd "$(dirname "$0")/.."
export WGPU_BACKEND="${WGPU_BACKEND:-gl}"
export LIBGL_ALWAYS_SOFTWARE="${LIBGL_ALWAYS_SOFTWARE:-1}"
out=target/viewer
bin=target/debug/ptm-viewer
stats=target/debug/examples/png_stats
good=tests/fixtures/ptmfitter-8x5/reference_8x5.ptm
# The session and preferences of these runs stay here, not in the user's configuration.
export XDG_CONFIG_HOME="$PWD/$out/config"

# ----- Inside Xvfb: the run driven by xdotool -----
if [ "${1:-}" = "--driven" ]; then
    shot() {
        import -window root "$out/driven-$1.png"
    }
    "$bin" "$good" --no-restore --size 1280x800 &
    viewer=$!
    trap 'kill "$viewer" 2>/dev/null || true' EXIT
    # The window's title names the file once it is read.
    wid=""
    for _ in $(seq 1 120); do
        wid=$(xdotool search --onlyvisible --name "reference_8x5" 2>/dev/null | head -n 1 || true)
        [ -n "$wid" ] && break
        sleep 0.25
    done
    [ -n "$wid" ] || { echo "viewer-smoke: the viewer's window never appeared" >&2; exit 1; }
    xdotool windowfocus --sync "$wid" 2>/dev/null || xdotool windowfocus "$wid"
    # The first render: poll until the map is on screen.
    for _ in $(seq 1 60); do
        shot 0-opened
        "$stats" "$out/driven-0-opened.png" --min-colours 64 --centre-not-background >/dev/null 2>&1 && break
        sleep 0.5
    done
    "$stats" "$out/driven-0-opened.png" --min-colours 64 --centre-not-background
    # Events take a frame or two; software GL at this size renders a frame in well under 1 s.
    settle() { sleep 1.5; }
    # A key held for 0.1 s, as a person presses it (xdotool's default press is a few µs long).
    press() {
        xdotool keydown "$1"
        sleep 0.1
        xdotool keyup "$1"
    }
    read -r x y w h < <(xwininfo -id "$wid" | awk '/Absolute upper-left X/{x=$NF} /Absolute upper-left Y/{y=$NF}
        /Width:/{w=$NF} /Height:/{h=$NF} END{print x, y, w, h}')
    # A click right of and above the centre of the image area: a light from the upper right.
    xdotool mousemove --sync $((x + w / 2 + 160)) $((y + h / 2 - 120)) click 1
    settle
    shot 1-clicked
    "$stats" "$out/driven-1-clicked.png" --centre-not-background --differs-from "$out/driven-0-opened.png" \
        --min-changed 20000
    # Off the image, so that the pointer's pixel readout does not change the next pictures.
    xdotool mousemove --sync $((x + 5)) $((y + h - 5))
    press F1
    settle
    shot 2-help
    "$stats" "$out/driven-2-help.png" --differs-from "$out/driven-1-clicked.png" --min-changed 20000
    press Escape
    settle
    shot 3-help-closed
    "$stats" "$out/driven-3-help-closed.png" --centre-not-background \
        --differs-from "$out/driven-2-help.png" --min-changed 20000
    press minus
    settle
    shot 4-zoomed-out
    "$stats" "$out/driven-4-zoomed-out.png" --centre-not-background \
        --differs-from "$out/driven-3-help-closed.png" --min-changed 20000
    press ctrl+q
    for _ in $(seq 1 40); do
        kill -0 "$viewer" 2>/dev/null || break
        sleep 0.25
    done
    if kill -0 "$viewer" 2>/dev/null; then
        echo "viewer-smoke: Ctrl+Q did not close the viewer" >&2
        exit 1
    fi
    trap - EXIT
    wait "$viewer"
    echo "viewer-smoke: driven run ok (click, F1, Escape, −, Ctrl+Q)"
    exit 0
fi

mkdir -p "$out" "$XDG_CONFIG_HOME"
bad="$out/not-a-map.txt"
printf 'these are notes, not a reflectance map\n' > "$bad"
# The workspace build (scripts/test.sh) made both; building one package alone would resolve other
# features and compile the dependencies again.
cargo build -q --workspace --bins --examples
run() {
    local name=$1
    shift
    timeout 300 xvfb-run -a -s "-screen 0 1280x800x24" "$bin" "$@" --no-restore --screenshot "$out/$name.png"
    "$stats" "$out/$name.png" --min-colours 64 --centre-not-background
}
run screenshot "$good"
run bad-then-good "$bad" "$good"
run good-then-bad "$good" "$bad"
timeout 120 xvfb-run -a -s "-screen 0 1280x800x24" bash "$0" --driven
echo "viewer-smoke: ok (screenshots in $out/)"
