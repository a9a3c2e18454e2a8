#!/usr/bin/env bash
# A job that outlives the shell that starts it, for work longer than one shell command may run
# (e.g. the full notebook, benchmarks/run_notebook.py, 10 to 25 minutes on a GPU):
#   bash benchmarks/gpu_detached.sh start NAME CMD [ARG...]
#       runs CMD in a new process session (it keeps running when this shell exits and its
#       process group is stopped), output in runs/NAME.detached.log, its exit code in
#       runs/NAME.detached.rc once it ends; refuses while a job of that NAME still runs
#   bash benchmarks/gpu_detached.sh wait NAME SECONDS
#       waits for it up to SECONDS, then prints the log's last lines; exits with the job's own
#       exit code once it has ended, 124 while it still runs (call again to wait on)
#   bash benchmarks/gpu_detached.sh stop NAME
#       stops the job and everything it started
set -u
usage() { sed -n '2,13p' "$0" >&2; exit 2; }
[ $# -ge 2 ] || usage
action=$1 name=$2; shift 2
case $name in *[!A-Za-z0-9_.-]*) echo "job name '$name': use letters, digits, _ . -" >&2; exit 2 ;; esac
mkdir -p runs
log=runs/$name.detached.log rc=runs/$name.detached.rc pidfile=runs/$name.detached.pid
running() { [ -f "$pidfile" ] && [ ! -f "$rc" ] && kill -0 "$(cat "$pidfile")" 2> /dev/null; }
case $action in
  start)
    [ $# -ge 1 ] || usage
    if running; then echo "job $name is still running (pid $(cat "$pidfile")); wait on it or stop it" >&2; exit 1; fi
    rm -f "$rc" "$log"
    # setsid: a session of its own, outside the caller's process group; the inner shell writes the
    # exit code where `wait` finds it (through a temporary name: a reader never sees half a code).
    setsid bash -c '"$@" > "$0.log.tmp" 2>&1; code=$?; mv "$0.log.tmp" "$0.log" 2>/dev/null; echo $code > "$0.rc.tmp" && mv "$0.rc.tmp" "$0.rc"' \
      "runs/$name.detached" "$@" < /dev/null > /dev/null 2>&1 &
    echo $! > "$pidfile"
    echo "job $name started (pid $!): $*" >&2 ;;
  wait)
    [ $# -eq 1 ] || usage
    case $1 in '' | *[!0-9]*) echo "wait $name: SECONDS '$1' must be a whole number" >&2; exit 2 ;; esac
    [ -f "$pidfile" ] || { echo "no job $name (start it first)" >&2; exit 2; }
    deadline=$((SECONDS + $1))
    while [ ! -f "$rc" ] && [ $SECONDS -lt $deadline ]; do
      running || break
      sleep 1
    done
    tail -n 20 "$log" 2> /dev/null || tail -n 20 "$log.tmp" 2> /dev/null
    if [ -f "$rc" ]; then
      code=$(cat "$rc"); echo "job $name ended with exit code $code" >&2; exit "$code"
    fi
    if running; then echo "job $name still running" >&2; exit 124; fi
    echo "job $name ended without an exit code (killed)" >&2; exit 137 ;;
  stop)
    if running; then kill -TERM -- "-$(cat "$pidfile")" 2> /dev/null; echo "job $name stopped" >&2; fi ;;
  *) usage ;;
esac
