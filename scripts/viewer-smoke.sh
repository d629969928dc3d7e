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
#
# All four runs share one Xvfb server that this script starts, on a display number the server
# picks itself (-displayfd), and stops (and waits for) at the end. Not `xvfb-run -a` per run:
# that picks a number by looking for /tmp/.X<n>-lock files and does not wait for the server it
# stops, so a run started right after another could get the number of a server still shutting
# down, whose exit would then remove the new server's socket. Even with one server, the driven
# run's viewer has twice found no X server ("Failed to open connection to X server", right
# after the third run's viewer left; not reproduced by hand in 4 runs and 300 connections).
# The server now runs with -noreset (no reset between runs), the driven run waits until it
# answers, and a viewer that still finds no server is started once more, saying so.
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

# Waits (up to 10 s) until the X server answers a client.
wait_for_server() {
    for _ in $(seq 1 40); do
        timeout 5 xdotool getdisplaygeometry >/dev/null 2>&1 && return 0
        sleep 0.25
    done
    echo "viewer-smoke: the X server on $DISPLAY does not answer" >&2
    return 1
}

# ----- The run driven by xdotool (on the server started below) -----
driven() {
    shot() {
        import -window root "$out/driven-$1.png"
    }
    # The window's title names the file once it is read. A viewer that found no X server is
    # started once more after the server answers again (see the note at the top); any other
    # early exit fails the run.
    wid=""
    for attempt in 1 2; do
        wait_for_server
        "$bin" "$good" --no-restore --size 1280x800 2> >(tee "$out/driven-stderr.txt" >&2) &
        viewer=$!
        for _ in $(seq 1 120); do
            wid=$(xdotool search --onlyvisible --name "reference_8x5" 2>/dev/null | head -n 1 || true)
            [ -n "$wid" ] && break
            kill -0 "$viewer" 2>/dev/null || break
            sleep 0.25
        done
        [ -n "$wid" ] && break
        if kill -0 "$viewer" 2>/dev/null; then
            echo "viewer-smoke: the viewer's window never appeared" >&2
            return 1
        fi
        wait "$viewer" 2>/dev/null || true
        viewer=""
        sleep 0.5
        if [ "$attempt" = 1 ] && grep -q "Failed to open connection to X server" "$out/driven-stderr.txt"; then
            echo "viewer-smoke: the viewer found no X server on $DISPLAY; starting it once more" >&2
            continue
        fi
        echo "viewer-smoke: the viewer exited before its window appeared" >&2
        return 1
    done
    [ -n "$wid" ] || { echo "viewer-smoke: the viewer's window never appeared" >&2; return 1; }
    # The first render: poll until the map is on screen.
    for _ in $(seq 1 60); do
        shot 0-opened
        "$stats" "$out/driven-0-opened.png" --min-colours 64 --centre-not-background >/dev/null 2>&1 && break
        sleep 0.5
    done
    "$stats" "$out/driven-0-opened.png" --min-colours 64 --centre-not-background
    # A screenshot after each event, repeated until the picture shows the event's effect (at
    # least 20000 pixels differ from the one before) or 10 s pass: a frame of software GL
    # takes well under 1 s here, but a loaded machine may be slower.
    expect_change() {
        local name=$1 before=$2 extra=${3:-}
        for _ in $(seq 1 20); do
            sleep 0.5
            shot "$name"
            # shellcheck disable=SC2086
            "$stats" "$out/driven-$name.png" $extra --differs-from "$out/driven-$before.png" \
                --min-changed 20000 >/dev/null 2>&1 && break
        done
        # shellcheck disable=SC2086
        "$stats" "$out/driven-$name.png" $extra --differs-from "$out/driven-$before.png" --min-changed 20000 || {
            echo "viewer-smoke: keyboard focus is on window $(xdotool getwindowfocus 2>&1), the viewer is $wid" >&2
            return 1
        }
    }
    # A key held for 0.1 s, as a person presses it (xdotool's default press is a few µs long).
    press() {
        xdotool keydown "$1"
        sleep 0.1
        xdotool keyup "$1"
    }
    read -r x y w h < <(xwininfo -id "$wid" | awk '/Absolute upper-left X/{x=$NF} /Absolute upper-left Y/{y=$NF}
        /Width:/{w=$NF} /Height:/{h=$NF} END{print x, y, w, h}')
    # A click right of and above the centre of the image area: a light from the upper right.
    timeout 10 xdotool mousemove --sync $((x + w / 2 + 160)) $((y + h / 2 - 120)) click 1
    expect_change 1-clicked 0-opened --centre-not-background
    # Off the image, so that the pointer's pixel readout does not change the next pictures.
    timeout 10 xdotool mousemove --sync $((x + 5)) $((y + h - 5))
    sleep 1
    shot 1-pointer-off
    # Keys go to the window that has the keyboard focus, which a window manager would give the
    # new window; Xvfb has none. winit passes keys on only after it has seen its window gain
    # the focus (an XInput2 FocusIn), so focus the root window first and then the viewer's: a
    # focus set while the window was still being mapped may have come before winit listened.
    root=$(xwininfo -root | awk '/Window id:/{print $4}')
    timeout 10 xdotool windowfocus --sync "$root" 2>/dev/null || xdotool windowfocus "$root"
    timeout 10 xdotool windowfocus --sync "$wid" 2>/dev/null || xdotool windowfocus "$wid"
    sleep 0.5
    press F1
    expect_change 2-help 1-pointer-off
    press Escape
    expect_change 3-help-closed 2-help --centre-not-background
    press minus
    expect_change 4-zoomed-out 3-help-closed --centre-not-background
    press ctrl+q
    for _ in $(seq 1 40); do
        kill -0 "$viewer" 2>/dev/null || break
        sleep 0.25
    done
    if kill -0 "$viewer" 2>/dev/null; then
        echo "viewer-smoke: Ctrl+Q did not close the viewer" >&2
        return 1
    fi
    wait "$viewer"
    viewer=""
    echo "viewer-smoke: driven run ok (click, F1, Escape, −, Ctrl+Q)"
}

mkdir -p "$out" "$XDG_CONFIG_HOME"
bad="$out/not-a-map.txt"
printf 'these are notes, not a reflectance map\n' > "$bad"
# The workspace build (scripts/test.sh) made both; building one package alone would resolve other
# features and compile the dependencies again.
cargo build -q --workspace --bins --examples

# One X server for every run. No -auth: with no authorisation configured, Xvfb accepts the
# local connections of this machine's users, and -nolisten tcp keeps it off the network.
xvfb_pid=""
viewer=""
stop_all() {
    if [ -n "$viewer" ]; then kill "$viewer" 2>/dev/null || true; fi
    if [ -n "$xvfb_pid" ]; then
        kill "$xvfb_pid" 2>/dev/null || true
        wait "$xvfb_pid" 2>/dev/null || true
    fi
}
trap stop_all EXIT
displayfd="$out/xvfb-display"
rm -f "$displayfd"
# -noreset: by default the server resets itself whenever its last client leaves, i.e. between
# every two runs here; a client connecting during a reset is the likeliest way one finds no
# server (the note at the top), though none was caught doing so.
Xvfb -displayfd 3 -screen 0 1280x800x24 -nolisten tcp -noreset 3>"$displayfd" 2>"$out/xvfb.log" &
xvfb_pid=$!
# Xvfb writes its display number once it accepts connections.
display=""
for _ in $(seq 1 100); do
    display=$(tr -dc 0-9 <"$displayfd" 2>/dev/null || true)
    [ -n "$display" ] && break
    kill -0 "$xvfb_pid" 2>/dev/null || break
    sleep 0.1
done
if [ -z "$display" ]; then
    cat "$out/xvfb.log" >&2
    echo "viewer-smoke: Xvfb did not start" >&2
    exit 1
fi
export DISPLAY=":$display"
unset WAYLAND_DISPLAY
echo "viewer-smoke: Xvfb on $DISPLAY"

run() {
    local name=$1
    shift
    timeout 300 "$bin" "$@" --no-restore --screenshot "$out/$name.png"
    "$stats" "$out/$name.png" --min-colours 64 --centre-not-background
}
run screenshot "$good"
run bad-then-good "$bad" "$good"
run good-then-bad "$good" "$bad"
# Every wait of the driven run is bounded (its loops, and `timeout` on each xdotool call that
# waits for the server), so it ends within two minutes or so.
driven
echo "viewer-smoke: ok (screenshots in $out/)"
