#!/usr/bin/env bash
# Export check: record a run (`swarm launch --record`), export it (`swarm export --foxglove`),
# read the export with @mcap/core and check every message against the official foxglove schemas
# (check_export.js); then the negative control: make_mutant.js breaks four messages of the export
# and check_export.js must FAIL with exactly those four problems. PASS needs both.
# usage: ./run_export.sh [MAP=random:40x40:seed=3] [STEPS=150] [ROBOTS=4] [ALGORITHM=proposed] [LIVE_SCHEMAS]
#   LIVE_SCHEMAS: a live.schemas.json from run_live.sh; the export's schemas must be the same bytes
set -u
cd "$(dirname "$0")" || exit 2
. ./common.sh
scenario "${@:1:4}"
LIVE_SCHEMAS=${5:-}
OUT=$(mktemp -d "${TMPDIR:-/tmp}/binswarm-foxglove-export.XXXXXX") || exit 2
echo "outputs: $OUT"
echo "map $MAP, $STEPS steps, $ROBOTS robots, $ALGORITHM"

T0=$(date +%s.%N)
CMD=("${LAUNCH[@]}" --record "$OUT/run.mcap" --no-files --quiet)
echo "+ ${CMD[*]}"
"${CMD[@]}" > "$OUT/launch.out" 2> "$OUT/launch.err" &
LPID=$!
if wait_gone "$LPID" 600; then wait "$LPID"; LAUNCH_RC=$?; else echo "launch still running after 600 s"; stop_launch; wait "$LPID"; LAUNCH_RC=$?; fi
LPID=""
echo "launch rc $LAUNCH_RC after $(elapsed "$T0") s; recording $(stat -c %s "$OUT/run.mcap" 2>/dev/null || echo "missing") bytes"
if [ "$LAUNCH_RC" -ne 0 ] || [ ! -s "$OUT/run.mcap" ]; then tail -20 "$OUT/launch.err"; echo "RUN_EXPORT: FAIL (the recorded run failed; outputs in $OUT)"; exit 1; fi

echo "+ ${SWARM[*]} export $OUT/run.mcap --foxglove $OUT/view.mcap"
timeout --foreground -k 10 600 "${SWARM[@]}" export "$OUT/run.mcap" --foxglove "$OUT/view.mcap" > "$OUT/export.out" 2> "$OUT/export.err"
EXPORT_RC=$?
echo "export rc $EXPORT_RC; view.mcap $(stat -c %s "$OUT/view.mcap" 2>/dev/null || echo "missing") bytes"
cat "$OUT/export.out" "$OUT/export.err" | tail -5
if [ "$EXPORT_RC" -ne 0 ] || [ ! -s "$OUT/view.mcap" ]; then echo "RUN_EXPORT: FAIL (the export failed; outputs in $OUT)"; exit 1; fi

echo "+ node check_export.js $OUT/view.mcap"
timeout --foreground -k 10 600 node check_export.js "$OUT/view.mcap" > "$OUT/export_check.out" 2>&1
CHECK_RC=$?
# everything but the samples
sed -n '1,/^samples:/p' "$OUT/export_check.out" | grep -v '^samples:'
sed -n '/^notes:/,$p' "$OUT/export_check.out"
echo "(samples: $OUT/export_check.out)"

echo; echo "--- negative control"
echo "+ node make_mutant.js $OUT/view.mcap $OUT/mutant.mcap && node check_export.js $OUT/mutant.mcap && node make_mutant.js --verify $OUT/mutant.result.json"
timeout --foreground -k 10 300 node make_mutant.js "$OUT/view.mcap" "$OUT/mutant.mcap"
MUT_RC=$?
NEG_RC=1
if [ $MUT_RC -eq 0 ]; then
  timeout --foreground -k 10 600 node check_export.js "$OUT/mutant.mcap" > "$OUT/mutant_check.out" 2>&1
  echo "check_export.js on the mutant: rc $? (1 = FAIL expected)"
  sed -n '/^problems:/,$p' "$OUT/mutant_check.out"
  node make_mutant.js --verify "$OUT/mutant.result.json"
  NEG_RC=$?
fi

SCHEMA_RC=0
if [ -n "$LIVE_SCHEMAS" ]; then
  echo; echo "--- live vs export schemas"
  node compare_schemas.js "$LIVE_SCHEMAS" "$OUT/view.schemas.json"
  SCHEMA_RC=$?
fi

echo
echo "export check: $([ $CHECK_RC -eq 0 ] && echo PASS || echo "FAIL (rc $CHECK_RC)"); negative control: $([ $NEG_RC -eq 0 ] && echo PASS || echo FAIL)$([ -n "$LIVE_SCHEMAS" ] && echo "; schemas: $([ $SCHEMA_RC -eq 0 ] && echo identical || echo DIFFERENT)")"
if [ $CHECK_RC -eq 0 ] && [ $NEG_RC -eq 0 ] && [ $SCHEMA_RC -eq 0 ]; then
  echo "RUN_EXPORT: PASS (outputs in $OUT)"; exit 0
fi
echo "RUN_EXPORT: FAIL (outputs in $OUT)"; exit 1
