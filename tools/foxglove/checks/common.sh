# Sourced by run_live.sh and run_export.sh (after they cd to this directory).
REPO=$(cd ../../.. && pwd)                      # binswarm's checkout: tools/foxglove/checks/../../..
export PYTHONPATH="$REPO${PYTHONPATH:+:$PYTHONPATH}"
SWARM=(python3 -m swarm.cli)
if [ ! -d node_modules/@foxglove/ws-protocol ] || [ ! -d node_modules/@mcap/core ]; then
  echo "node_modules missing: run 'npm ci' in $(pwd) first" >&2
  exit 2
fi
LPID=""                                          # the one launch this script starts, if any

# alive PID: whether PID is still running (and not a zombie of ours)
alive() { kill -0 "$1" 2>/dev/null; }

# wait_gone PID SECONDS: wait (bounded) for PID to end by itself; 0 if it did
wait_gone() {
  local pid=$1 n=$(( $2 * 5 ))
  for ((i = 0; i < n; i++)); do alive "$pid" || return 0; sleep 0.2; done
  ! alive "$pid"
}

# stop_launch: SIGTERM the launch we started (the supervisor then stops its own children), SIGKILL
# after 15 s; only that PID
stop_launch() {
  if [ -n "$LPID" ] && alive "$LPID"; then
    echo "stopping launch pid $LPID (SIGTERM)"
    kill -TERM "$LPID" 2>/dev/null
    wait_gone "$LPID" 15 || { echo "launch pid $LPID still running: SIGKILL"; kill -KILL "$LPID" 2>/dev/null; }
  fi
}
trap stop_launch EXIT
trap 'exit 130' INT TERM

# scenario MAP STEPS ROBOTS ALGORITHM (each optional): the run both checks launch, as LAUNCH (the
# `swarm launch` command line without its outputs) and MAP, STEPS, ROBOTS, ALGORITHM
scenario() {
  MAP=${1:-random:40x40:seed=3}
  STEPS=${2:-150}
  ROBOTS=${3:-4}
  ALGORITHM=${4:-proposed}
  LAUNCH=("${SWARM[@]}" launch --map "$MAP" --steps "$STEPS" --robots "$ROBOTS" --algorithm "$ALGORITHM")
}

# elapsed T0: seconds since T0 (date +%s.%N)
elapsed() { python3 -c "import sys, time; print(f'{time.time() - float(sys.argv[1]):.2f}')" "$1"; }
