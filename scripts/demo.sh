#!/bin/sh
# The main job (make run): goniod on the built-in mock lab serves the page
# and the API, the demo scan is started over HTTP with `gonio scan`, its
# progress printed until the automatic fit is done, then the fitted
# parameters next to the virtual sample's true ones. goniod keeps serving
# the page until Ctrl-C (DEMO_STAY=0: it stops once the fit is in).
# tests/demo_test.sh runs it with its own state directory (DEMO_STATE), a
# free port (PORT=0) and a shorter request (DEMO_REQUEST).
B=${B:-build}
STATE=${DEMO_STATE:-$B/run}
PORT=${PORT:-8750}
STAY=${DEMO_STAY:-1}
REQUEST=${DEMO_REQUEST:-scenes/demo-scan.json}
mkdir -p "$STATE"
rm -f "$STATE/port"
"$B/goniod" --state-dir "$STATE" --http-port "$PORT" --port-file "$STATE/port" 2>"$STATE/goniod.log" &
pid=$!
trap 'kill -TERM $pid 2>/dev/null; wait $pid; exit 130' INT TERM
for i in $(seq 100); do [ -s "$STATE/port" ] && break; kill -0 $pid 2>/dev/null || break; sleep 0.1; done
if [ ! -s "$STATE/port" ]; then
    echo "demo: goniod did not start:"; cat "$STATE/goniod.log"; exit 1
fi
export GONIOD_URL="http://127.0.0.1:$(cat "$STATE/port")" GONIOD_TOKEN_FILE="$STATE/token"
echo "demo: goniod serves $GONIOD_URL/ (the page; the API under $GONIOD_URL/api/v1/, log in $STATE/goniod.log)"
id=$("$B/gonio" scan start "$REQUEST") || { kill -TERM $pid; wait $pid; exit 1; }
echo "demo: scan $id started; open $GONIOD_URL/ to watch it"
last=""
rc=0
while :; do
    if ! kill -0 $pid 2>/dev/null; then
        echo "demo: goniod stopped unexpectedly:"; tail -n 5 "$STATE/goniod.log"; exit 1
    fi
    line=$("$B/gonio" scan show "$id" | head -n 2 | tr '\n' ' ')
    st=$("$B/gonio" scan status)
    prog=$(printf '%s\n' "$st" | sed -n 's/^progress *//p')$(printf '%s\n' "$st" | sed -n 's/^fit *\(running.*\)/; fit \1/p')
    case "$line" in
    *": done,"*"fit "*[a-z]*) case "$line" in *"none yet"*) ;; *) break ;; esac ;;
    *": failed,"* | *": aborted,"* | *": interrupted,"*) echo "demo: $line"; rc=1; break ;;
    esac
    [ "$prog" != "$last" ] && echo "demo: $prog" && last=$prog
    sleep 2
done
"$B/gonio" scan show "$id"
echo "demo: measured and fitted curves: $GONIOD_URL/?scan=$id; SSDD: $GONIOD_URL/api/v1/scans/$id/bsdf?format=ssdd"
if [ "$STAY" = 1 ]; then
    echo "demo: goniod keeps serving; Ctrl-C stops it"
    wait $pid
else
    kill -TERM $pid
    wait $pid || rc=1
fi
exit $rc
