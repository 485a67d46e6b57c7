#!/usr/bin/env bash
# The terminal teacher driven through tmux (a real pseudo-terminal): keys in, labels out.
#  Run A: session 1 answered with 1, 2, =; session 2 with s, 1, q (stop feedback).
#  Run B: one answer, the program killed mid-session, restarted: the answered comparison is not
#         asked again, and the trainer gets the logged answer plus the new ones.
# The trainer's labels.log (after its header, one line per session: <session> <draws> <stop>
# <count> then <label> <first> <second> per answer, then the line's CRC-32) shows what reached
# it, in order.
# Usage: terminal_tmux.sh <human_label_session program> <work dir in the build tree>
set -euo pipefail
prog=$1
work=$2
command -v tmux >/dev/null || { echo "terminal_tmux: tmux is missing (scripts/deps.sh installs it)" >&2; exit 1; }
rm -rf "$work"
mkdir -p "$work"
sock="$work/tmux.sock"
t() { tmux -S "$sock" "$@"; }
trap 't kill-server >/dev/null 2>&1 || true' EXIT

start() {  # start <run dir>
  t new-session -d -s pbrl -x 110 -y 40 "$prog terminal $1; echo PROGRAM-EXITED; sleep 60"
}
screen() { t capture-pane -p -t pbrl; }
expect() {  # expect <text> [seconds]
  local end=$((SECONDS + ${2:-60}))
  while [ $SECONDS -lt $end ]; do
    screen | grep -qF -- "$1" && return 0
    sleep 0.1
  done
  echo "terminal_tmux: timed out waiting for: $1; the screen was:" >&2
  screen >&2
  exit 1
}
key() { t send-keys -t pbrl -l -- "$1"; }
labels() { awk '!/^#/ { for (i = 5; i < 5 + 3 * $4; i += 3) printf "%s ", $i }' "$1/labels.log" | sed 's/ $//'; }

# Run A.
start "$work/a"
expect "Session 1: comparison 1 of 3 | answered 0 of 6"
screen > "$work/screen_a.txt"
grep -q "Which is better" "$work/screen_a.txt"
grep -q "|.*S.*|" "$work/screen_a.txt" || grep -q "E" "$work/screen_a.txt"
key 1; expect "Session 1: comparison 2 of 3 | answered 1 of 6"
key x; key 2; expect "Session 1: comparison 3 of 3 | answered 2 of 6"
key =; expect "Session 2: comparison 1 of 3 | answered 3 of 6"
key s; expect "Session 2: comparison 2 of 3 | answered 4 of 6"
key 1; expect "Session 2: comparison 3 of 3 | answered 5 of 6"
key q; expect "PROGRAM-EXITED"
screen | grep -q "Feedback stopped for this run" || { echo "no stop message" >&2; exit 1; }
got=$(labels "$work/a")
[ "$got" = "0 1 2 3 0 3" ] || { echo "run A: trainer labels '$got', expected '0 1 2 3 0 3'" >&2; exit 1; }
grep -q '"stop":true' "$work/a/human_labels.jsonl" || { echo "run A: no stop in the human log" >&2; exit 1; }
t kill-session -t pbrl

# Run B: killed after one answer, then restarted.
start "$work/b"
expect "Session 1: comparison 1 of 3"
key 2; expect "Session 1: comparison 2 of 3"
t kill-session -t pbrl
[ ! -f "$work/b/labels.log" ] || ! grep -qv '^#' "$work/b/labels.log" || { echo "run B: the trainer got labels before the session ended" >&2; exit 1; }
start "$work/b"
expect "Session 1: comparison 2 of 3 | answered 1 of 6"
screen | grep -q "comparison 1 of 3" && { echo "run B: comparison 1 asked again" >&2; exit 1; }
key 1; expect "Session 1: comparison 3 of 3"
key =; expect "Session 2: comparison 1 of 3"
key q; expect "PROGRAM-EXITED"
got=$(labels "$work/b")
[ "$got" = "1 0 2 3 3 3" ] || { echo "run B: trainer labels '$got', expected '1 0 2 3 3 3'" >&2; exit 1; }
grep -q "asked 6" "$work/b/result.txt"
echo "terminal tmux: keys reached the trainer in order, and a restart did not ask again"
