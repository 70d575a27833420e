#!/usr/bin/env bash
# Live check: `swarm launch --foxglove` on a free port; as soon as its stderr says "live view:",
# the official npm FoxgloveClient (live_client.js) connects, subscribes to every channel and
# decodes every message until the viewer ends the connection after the run; meanwhile
# probe_subprotocol.js tries the WebSocket subprotocols. PASS needs all three to succeed: the
# client's check (see live_client.js), the probe ("foxglove.sdk.v1" accepted) and the launch
# (exit 0).
# usage: ./run_live.sh [MAP=random:40x40:seed=3] [STEPS=150] [ROBOTS=4] [ALGORITHM=proposed]
set -u
cd "$(dirname "$0")" || exit 2
. ./common.sh
scenario "$@"
MAX_CLIENT_S=180       # the client's bound (it normally ends when the viewer closes the connection)
OUT=$(mktemp -d "${TMPDIR:-/tmp}/binswarm-foxglove-live.XXXXXX") || exit 2
echo "outputs: $OUT"
PORT=$(python3 -c "from swarm.net.transport import free_port; print(free_port())") || exit 2
URL="ws://127.0.0.1:$PORT"
echo "map $MAP, $STEPS steps, $ROBOTS robots, $ALGORITHM; viewer on $URL"

T0=$(date +%s.%N)
CMD=("${LAUNCH[@]}" --foxglove "127.0.0.1:$PORT" --no-files --no-record --quiet)
echo "+ ${CMD[*]}"
"${CMD[@]}" > "$OUT/launch.out" 2> "$OUT/launch.err" &
LPID=$!
echo "launch pid $LPID"

# the "live view:" line (printed once the server listens), bounded
for ((i = 0; i < 2400; i++)); do
  grep -q "live view:" "$OUT/launch.err" && break
  alive "$LPID" || break
  sleep 0.05
done
if ! grep -q "live view:" "$OUT/launch.err"; then
  echo "FAIL: no 'live view:' line within 120 s (launch alive: $(alive "$LPID" && echo yes || echo no))"
  tail -20 "$OUT/launch.err"
  exit 1
fi
echo "live-view line seen after $(elapsed "$T0") s (epoch $(date +%s.%N)): $(grep 'live view:' "$OUT/launch.err")"

# the client at once; the probe half a second later, beside it
timeout --foreground -k 5 $((MAX_CLIENT_S + 20)) node live_client.js "$URL" --max "$MAX_CLIENT_S" --out "$OUT" --expect-end \
  > "$OUT/live.out" 2>&1 &
CPID=$!
sleep 0.5
timeout --foreground -k 5 30 node probe_subprotocol.js "$URL" > "$OUT/probe.out" 2>&1
PROBE_RC=$?
wait "$CPID"
CLIENT_RC=$?
echo "client ended after $(elapsed "$T0") s, rc $CLIENT_RC"

# the launch ends by itself after the run (bounded), else it is stopped
if wait_gone "$LPID" 90; then wait "$LPID"; LAUNCH_RC=$?; else echo "launch still running 90 s after the client"; stop_launch; wait "$LPID"; LAUNCH_RC=$?; fi
LPID=""
echo "launch ended after $(elapsed "$T0") s, rc $LAUNCH_RC"

echo; echo "--- subprotocol probe ($OUT/probe.out)"; cat "$OUT/probe.out"
echo; echo "--- live client ($OUT/live.out; summary, samples not shown)"
grep -E "^(FoxgloveClient|client started|connecting|\[|serverInfo)" "$OUT/live.out" | grep -v advertise
grep -c 'advertise: ' "$OUT/live.out" | sed 's/^/advertise lines: /'
sed -n '/^==== summary/,/^-- sample/p' "$OUT/live.out" | grep -v '^-- sample'
sed -n '/^problems:/,$p' "$OUT/live.out"
echo; echo "--- launch stdout"; cat "$OUT/launch.out"
echo "--- launch stderr (last 10 lines)"; tail -10 "$OUT/launch.err"

echo
echo "client: $([ $CLIENT_RC -eq 0 ] && echo PASS || echo "FAIL (rc $CLIENT_RC)"); probe: $([ $PROBE_RC -eq 0 ] && echo PASS || echo "FAIL (rc $PROBE_RC)"); launch rc: $LAUNCH_RC"
if [ $CLIENT_RC -eq 0 ] && [ $PROBE_RC -eq 0 ] && [ $LAUNCH_RC -eq 0 ]; then
  echo "RUN_LIVE: PASS (outputs in $OUT)"; exit 0
fi
echo "RUN_LIVE: FAIL (outputs in $OUT)"; exit 1
