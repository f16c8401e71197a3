# checks.sh - sourced by the shell checks (from the source tree's root):
# ok and bad count the checks, summary LABEL prints the last line that
# tests/run.sh reads ("LABEL: N passed, N failed") and fails if any did;
# mock_goniod starts goniod on the mock lab for a check.
pass=0
fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }
summary() {
    echo "$1: $pass passed, $fail failed"
    [ "$fail" -eq 0 ]
}
# mock_goniod LABEL: goniod ($B/goniod) on the built-in mock lab on a free
# loopback port, its state and log (goniod.log) in a new $tmp, killed and
# removed on exit; sets tmp, pid and URL, or fails the check, prints
# LABEL's summary and exits.
mock_goniod() {
    tmp=$(mktemp -d)
    "$B/goniod" --state-dir "$tmp" --http-port 0 --port-file "$tmp/port" 2>"$tmp/goniod.log" &
    pid=$!
    trap 'kill -9 $pid 2>/dev/null; rm -rf "$tmp"' EXIT
    for i in $(seq 100); do [ -s "$tmp/port" ] && break; sleep 0.1; done
    [ -s "$tmp/port" ] && ok || { bad "goniod did not start: $(cat "$tmp/goniod.log")"; summary "$1"; exit 1; }
    URL="http://127.0.0.1:$(cat "$tmp/port")"
}
