#!/bin/sh
# browser_test.sh - the page driven in headless Chromium (tests/browser/
# page_test.js, puppeteer-core from npm, installed by scripts/deps.sh into
# build/browser/) against goniod on the built-in mock lab on a free port
# (and a second one on its copy with a scripted interlock).
# Screenshots go to build/test-artifacts/. Ends with "browser: N passed,
# N failed".
B=${B:-build}
. tests/checks.sh
mods=$B/browser/node_modules
if [ ! -f "$mods/puppeteer-core/package.json" ]; then
    bad "puppeteer-core is not installed in $mods (scripts/deps.sh installs it)"
    summary browser
    exit 1
fi
art=$B/test-artifacts
mkdir -p "$art"
mock_goniod browser
# the node test prints its own summary line: pass it on, counting with ours
out=$(NODE_PATH="$mods" timeout 600 node tests/browser/page_test.js "$URL" "$tmp/token" \
    "$tmp/goniod.log" "$(cd "$art" && pwd)" "$B/goniod" daemon/mocklab.ini 2>&1)
rc=$?
printf '%s\n' "$out" | grep -v '^browser: '
n_pass=$(printf '%s\n' "$out" | sed -n 's/^browser: \([0-9]*\) passed, \([0-9]*\) failed$/\1/p')
n_fail=$(printf '%s\n' "$out" | sed -n 's/^browser: \([0-9]*\) passed, \([0-9]*\) failed$/\2/p')
if [ -z "$n_pass" ]; then
    bad "the browser test printed no summary (exit $rc)"
else
    pass=$((pass + n_pass))
    fail=$((fail + n_fail))
    [ "$rc" -eq 0 ] || [ "$n_fail" -gt 0 ] || bad "the browser test exited $rc"
fi
kill -TERM $pid
wait $pid && ok || bad "goniod did not stop cleanly: $(tail -n 3 "$tmp/goniod.log")"
summary browser
