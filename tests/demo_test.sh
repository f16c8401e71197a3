#!/bin/sh
# The main job (make run, scripts/demo.sh) as the README gives it, with a
# shorter request, its own state directory, a free port and DEMO_STAY=0:
# goniod starts on the built-in mock lab, the scan is started, progress is
# printed, the fit's sigma is printed next to the virtual sample's true 10
# deg and comes close to it, the URL is printed, and the script exits 0.
# Ends with "demo: N passed, N failed".
B=${B:-build}
. tests/checks.sh
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
B=$B DEMO_STATE="$tmp" PORT=0 DEMO_STAY=0 DEMO_REQUEST=tests/e2e-scan.json sh scripts/demo.sh >"$tmp/out" 2>&1
rc=$?
[ $rc -eq 0 ] && ok || bad "demo exit $rc: $(tail -5 "$tmp/out")"
grep -q "^demo: goniod serves http://127.0.0.1:[0-9]*/" "$tmp/out" && ok || bad "no URL to look at"
grep -q "^demo: scan 1 started" "$tmp/out" && ok || bad "no scan started: $(head -5 "$tmp/out")"
grep -q "^demo: [0-9]* / 195 " "$tmp/out" && ok || bad "no progress printed"
grep -q "^scan        1: done, 195 of 195 points" "$tmp/out" && ok || bad "scan not done: $(grep '^scan' "$tmp/out")"
sigma=$(sed -n 's/^  fitted    sigma *\([0-9.]*\).*/\1/p' "$tmp/out")
awk -v s="$sigma" 'BEGIN { exit !(s > 9.8 && s < 10.2) }' && ok || bad "fitted sigma '$sigma', true 10"
grep -q "^  true      gauss:sigma=10 " "$tmp/out" && ok || bad "the true parameters are not printed"
# a pure gauss: the fit keeps the gauss family and no hybrid nodes, and says why
grep -q "^  family    lowest BIC of every family: gauss .*(kept)" "$tmp/out" && ok || bad "family: $(grep '^  family' "$tmp/out")"
grep -q "^  hybrid    0 nodes: " "$tmp/out" && ok || bad "nodes kept for a pure gauss: $(grep '^  hybrid' "$tmp/out")"
grep -q "^  engine    within 0\.[0-9]* % of a curve's peak" "$tmp/out" && ok || bad "no engine error: $(grep '^  engine' "$tmp/out")"
grep -q "^demo: measured and fitted curves: http://127.0.0.1:[0-9]*/?scan=1" "$tmp/out" && ok || bad "no curves URL"
summary demo
