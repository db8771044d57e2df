#!/usr/bin/env bash
# Real-terminal check of the operator app: run `zeno-session` (no arguments, the embedded
# defaults) inside tmux, drive one whole trial with send-keys — the subject captured from
# the bundled RGB video, so MediaPipe runs in its child process — and capture the screen
# after every step into one text file. Fails when a step's screen does not appear, or when
# a native log line (MediaPipe / TensorFlow Lite / absl / glog) lands on the screen.
#
#   scripts/tmux_check.sh [OUT.txt]        (default: benchmarks/results/tmux_check.txt)
#
# Needs tmux. Sessions go to a temporary folder (ZENO_SESSIONS), removed at the end.
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PYTHON:-$HERE/../venv/bin/python}"
[ -x "$PY" ] || PY="$(command -v python3)"
OUT="${1:-$HERE/benchmarks/results/tmux_check.txt}"
VIDEO="$(ls "$HERE"/assets/recordings/kard-rgb-video/*.mp4 2>/dev/null | head -n 1 || true)"
NAME="zeno_check_$$"
SOCK="zeno_check_$$"  # a private tmux server (-L): other tmux users cannot end it, nor it them
tmux() { command tmux -L "$SOCK" "$@"; }
TMP="$(mktemp -d)"
mkdir -p "$(dirname "$OUT")"
: > "$OUT"

cleanup() {
    tmux kill-server 2>/dev/null || true  # only this script's private server (-L)
    rm -rf "$TMP"
}
trap cleanup EXIT

command -v tmux >/dev/null || { echo "tmux_check: tmux is not installed" >&2; exit 2; }

snap() {  # snap LABEL: append the visible screen to $OUT
    { echo "===== $1 ====="; tmux capture-pane -p -t "$NAME"; } >> "$OUT"
}

wait_for() {  # wait_for TEXT SECONDS LABEL: poll the screen until TEXT shows up
    local text="$1" limit="$2" label="$3" t=0
    while ! tmux capture-pane -p -t "$NAME" | grep -qF -- "$text"; do
        sleep 0.25
        t=$((t + 1))
        if [ "$t" -ge $((limit * 4)) ]; then
            snap "$label (TIMEOUT waiting for '$text')"
            echo "tmux_check: FAIL at $label: '$text' not on screen after ${limit}s (see $OUT)" >&2
            exit 1
        fi
    done
    sleep 0.3
    snap "$label"
}

key() { tmux send-keys -t "$NAME" "$@"; sleep 0.4; }

tmux new-session -d -s "$NAME" -x 140 -y 45 \
    "cd '$HERE' && ZENO_SESSIONS='$TMP/sessions' TERM=xterm-256color '$PY' -m zeno_session; \
     echo \"APP EXITED WITH STATUS \$?\"; sleep 60"

wait_for "Start session" 20 "1 setup (embedded defaults)"
key F5
wait_for "Accept" 30 "2 trainer demonstration"
key a
wait_for "within the robot limits" 60 "3 DMP (tau already raised to the speed limits)"
key F5
wait_for "press p to play" 30 "4 robot replay ready"
key p
wait_for "robot moving" 15 "5 robot streaming"
wait_for "p play again" 120 "6 robot played"
if tmux capture-pane -p -t "$NAME" | grep -qF "Robot fault"; then
    # e.g. the player's watchdog on a heavily loaded machine: shown as a message, the take
    # is kept with status "fault", and the trial can go on
    echo "tmux_check: note: the replay ended with a robot fault (shown in the app)" | tee -a "$OUT"
    key Enter
fi
key n
wait_for "Subject source" 15 "7 subject imitation"
if [ -n "$VIDEO" ]; then
    # replace the prefilled skeleton file by the bundled video, then enter starts the capture
    sleep 1  # let the source field take focus (a loaded machine can be slow to)
    tmux send-keys -t "$NAME" End C-u
    tmux send-keys -t "$NAME" -l "$VIDEO"
    wait_for "$(basename "$VIDEO")" 10 "7b video path typed"
    key Enter
    wait_for "processing" 60 "8 video being processed (MediaPipe child process)"
else
    key F5
fi
wait_for "weighted score" 240 "9 score"
# reject: always allowed (accept is refused when the proposal breaks the robot limits)
key r
wait_for "decision: reject" 15 "10 proposal rejected"
key F2
wait_for "weighted score over trials" 15 "11 history"
key Escape
# e-stop from another screen while the robot moves: replay from the score screen, open
# the history, press x; the replay must end "stopped" with torque off
key p
wait_for "step 3/5 Robot replay" 15 "12 robot replay again"
key p
wait_for "robot moving" 15 "13 robot streaming again"
key F2
wait_for "weighted score over trials" 15 "14 history while the robot moves"
key x
wait_for "EMERGENCY STOP" 5 "15 e-stop pressed on the history screen"
key Escape
wait_for "emergency stop: torque switched off" 15 "16 replay ended by the e-stop"
key C-q
wait_for "APP EXITED WITH STATUS 0" 20 "17 quit"

# native log lines that must never reach the screen (they go to the capture log file)
if grep -nE "INFO: Created TensorFlow|XNNPACK|WARNING: All log messages|^[IWEF][0-9]{4} [0-9:.]+ +[0-9]+ |absl::|gl_context|GL version|inference_feedback_manager|landmark_projection" "$OUT"; then
    echo "tmux_check: FAIL: a native log line landed on the screen (see $OUT)" >&2
    exit 1
fi
echo "tmux_check: OK — a whole trial ran in a real terminal; screens in $OUT"
