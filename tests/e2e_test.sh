#!/bin/sh
# The main job end to end, as an operator and a browser see it: goniod on
# the built-in mock lab on a free loopback port, a scan started with
# `gonio scan` and the token, the page loaded in Debian's headless
# Chromium while the scan runs (no console output but the page's own
# "ready" line, measured points plotted, progress advancing, the running
# estimate in `gonio scan status` and on the page) and after the
# fit (fitted lines), the fitted sigma near the virtual sample's 10 deg,
# the points CSV read by gonio fit, a BSDF download, gonio export of both
# scans from the database (the daemon stopped), control without the
# token refused, an adaptive scan's line in the status and on the page,
# SIGTERM a clean stop. Screenshots go to
# build/test-artifacts/. Ends with "e2e: N passed, N failed".
B=${B:-build}
. tests/checks.sh
art=$B/test-artifacts
mkdir -p "$art"
mock_goniod e2e
export GONIOD_URL="$URL" GONIOD_TOKEN_FILE="$tmp/token"
G="$B/gonio"
[ "$(stat -c %a "$tmp/token")" = 600 ] && ok || bad "token file mode $(stat -c %a "$tmp/token")"
GONIOD_TOKEN_FILE=/dev/null "$G" scan start tests/e2e-scan.json >/dev/null 2>"$tmp/err"
[ $? -eq 1 ] && grep -q "401" "$tmp/err" && ok || bad "start without the token: $(cat "$tmp/err")"
# the scan at twice the points (about 20 s on the mock lab): it must still
# run after a page load under load, for the pause
sed 's/"near_step_deg": 1, "far_step_deg": 8/"near_step_deg": 0.5, "far_step_deg": 4/' tests/e2e-scan.json >"$tmp/scan.json"
grep -q '"near_step_deg": 0.5' "$tmp/scan.json" && ok || bad "the e2e request's grid was not refined"
id=$("$G" scan start "$tmp/scan.json") && ok || bad "scan start"

browse() { # URL OUT.html [screenshot.png]
    prof=$(mktemp -d)
    shot=""
    [ -n "${3:-}" ] && shot="--screenshot=$3 --window-size=1100,800"
    timeout 120 chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run \
        --disable-background-networking --disable-component-update --disable-sync --user-data-dir="$prof" \
        --enable-logging=stderr --v=0 --virtual-time-budget=4000 $shot --dump-dom "$1" >"$2" 2>"$2.log"
    rc=$?
    rm -rf "$prof"
    return $rc
}
console_clean() { # LOG: the page's ready line, and no other console line
    grep -q 'CONSOLE.*"goniolab page ready"' "$1" || return 1
    ! grep 'CONSOLE' "$1" | grep -v '"goniolab page ready"' | grep -q .
}
done_of() { sed -n 's/.*id="progress">\([0-9]*\) \/.*/\1/p' "$1" | head -n 1; }

# wait until points are in, then look at the page twice while it runs
for i in $(seq 300); do "$G" scan status | grep -q "progress    [1-9]" && break; sleep 0.1; done
browse "$URL/" "$tmp/page1.html" "$art/page-during-scan.png" && ok || bad "chromium (during the scan)"
console_clean "$tmp/page1.html.log" && ok || bad "console during the scan: $(grep CONSOLE "$tmp/page1.html.log")"
n1=$(sed -n 's/.*id="plot-T"[^>]*data-measured="\([0-9]*\)".*/\1/p' "$tmp/page1.html" | head -n 1)
[ "${n1:-0}" -gt 0 ] && ok || bad "no measured points plotted"
d1=$(done_of "$tmp/page1.html")
# pause and resume while it is young
"$G" scan pause "$id" >/dev/null && ok || bad "pause"
for i in $(seq 100); do "$G" scan status | grep -q "paused" && break; sleep 0.1; done
"$G" scan status | grep -q "^scan        $id paused paused on request" && ok || bad "not paused: $("$G" scan status)"
"$G" scan list | grep -q "^ *$id  paused " && ok || bad "list: $("$G" scan list)"
"$G" scan resume "$id" >/dev/null && ok || bad "resume"
sleep 3
browse "$URL/" "$tmp/page2.html" && ok || bad "chromium (again)"
d2=$(done_of "$tmp/page2.html")
# the running estimate, once the first incidence's curves are in: in the
# CLI's status and on the page
for i in $(seq 300); do "$G" scan status | grep -q "^estimate    gauss sigma" && break; sleep 0.1; done
"$G" scan status | grep "^estimate    gauss sigma [0-9.]* +- [0-9.e-]*, rms [0-9.]* on [0-9]* curves" \
    | awk '{ s = $4 - 10; exit !(s < 0.1 && s > -0.1) }' && ok \
    || bad "no running estimate near sigma 10 in the status: $("$G" scan status | grep estimate)"
browse "$URL/" "$tmp/page-est.html" && grep -q 'id="estimate">gauss sigma [0-9.]* ± [0-9.e-]*, rms' "$tmp/page-est.html" \
    && ok || bad "no running estimate on the page: $(grep -o 'id="estimate">[^<]*' "$tmp/page-est.html")"
[ -n "$d1" ] && [ -n "$d2" ] && [ "$d2" -gt "$d1" ] && ok || bad "progress did not advance on the page ($d1 -> $d2)"
grep -q 'id="adaptive">– (fixed grid)' "$tmp/page1.html" && ok || bad "a fixed grid's adaptive line: $(grep -o 'id="adaptive">[^<]*' "$tmp/page1.html")"
[ -s "$art/page-during-scan.png" ] && ok || bad "no screenshot"

# the scan ends, the fit follows
for i in $(seq 900); do
    "$G" scan show "$id" >"$tmp/show" 2>&1
    grep -q "^fit" "$tmp/show" && ! grep -q "none yet" "$tmp/show" && break
    sleep 0.5
done
cat "$tmp/show"
grep -q "scan        $id: done" "$tmp/show" && ok || bad "scan not done: $(cat "$tmp/show")"
sigma=$(sed -n 's/^  fitted    sigma *\([0-9.]*\).*/\1/p' "$tmp/show")
awk -v s="$sigma" 'BEGIN { exit !(s > 9.8 && s < 10.2) }' && ok || bad "fitted sigma '$sigma', true 10"
grep -q "true      gauss:sigma=10" "$tmp/show" && ok || bad "the virtual sample is not shown"
browse "$URL/?scan=$id" "$tmp/page3.html" "$art/page-fitted.png" && ok || bad "chromium (after the fit)"
console_clean "$tmp/page3.html.log" && ok || bad "console after the fit: $(grep CONSOLE "$tmp/page3.html.log")"
grep -q 'id="plot-T"[^>]*data-fitted="[1-9]' "$tmp/page3.html" && ok || bad "no fitted curves on the page"
grep -q 'sigma' "$tmp/page3.html" && ok || bad "no fitted parameters on the page"
grep -q "bsdf?format=ssdd" "$tmp/page3.html" && ok || bad "no BSDF download links"

# downloads and control
"$G" scan export "$id" -o "$tmp/points.csv" && "$G" fit --data "$tmp/points.csv" --model gauss --hybrid off >"$tmp/fit" 2>&1 \
    && ok || bad "the points CSV does not fit: $(tail -2 "$tmp/fit")"
"$G" scan export "$id" --format ssdd --dir glass-air -o "$tmp/face.ssdd" && head -n 1 "$tmp/face.ssdd" | grep -q "VERSION 0.2" \
    && ok || bad "SSDD download"
"$G" scan export "$id" --format zemax --dir air-glass --type btdf -o "$tmp/face.bsdf" && grep -q "^Source" "$tmp/face.bsdf" \
    && ok || bad "Zemax download"
GONIOD_TOKEN_FILE=/dev/null "$G" scan abort "$id" 2>"$tmp/err"
[ $? -eq 1 ] && grep -q 401 "$tmp/err" && ok || bad "abort without the token: $(cat "$tmp/err")"
"$G" scan abort "$id" 2>"$tmp/err"
[ $? -eq 1 ] && grep -q 409 "$tmp/err" && ok || bad "abort of a done scan: $(cat "$tmp/err")"
# a refit of the done scan with another model, through the CLI and the API
GONIOD_TOKEN_FILE=/dev/null "$G" scan fit "$id" --model cauchy 2>"$tmp/err"
[ $? -eq 1 ] && grep -q 401 "$tmp/err" && ok || bad "refit without the token: $(cat "$tmp/err")"
"$G" scan fit "$id" --model spline 2>"$tmp/err"
[ $? -eq 1 ] && grep -q 400 "$tmp/err" && ok || bad "refit with an unknown model: $(cat "$tmp/err")"
"$G" scan fit "$id" --model cauchy --hybrid off | grep -q "fit accepted" && ok || bad "refit"
for i in $(seq 600); do
    "$G" scan show "$id" >"$tmp/show2" 2>&1
    grep -q "scan        $id: done" "$tmp/show2" && grep -q "gamma" "$tmp/show2" && break
    sleep 0.5
done
grep -q "gamma" "$tmp/show2" && ok || bad "the refit's cauchy parameters are not shown: $(cat "$tmp/show2")"
# an adaptive scan: its rounds and why it stopped in the CLI's status and
# on the page, once it is done
aid=$("$G" scan start tests/e2e-adaptive.json) && ok || bad "adaptive scan start"
for i in $(seq 900); do
    "$G" scan show "$aid" >"$tmp/ashow" 2>&1
    grep -q "scan        $aid: done" "$tmp/ashow" && grep -q "^fit" "$tmp/ashow" && ! grep -q "none yet" "$tmp/ashow" && break
    sleep 0.5
done
grep -q "scan        $aid: done" "$tmp/ashow" && ok || bad "adaptive scan not done: $(cat "$tmp/ashow")"
"$G" scan status >"$tmp/astatus"
grep -E "^adaptive    [1-9][0-9]* rounds, worst relative std sigma [0-9.e-]+ \(target 0.00012\); (target met|cap reached)" \
    "$tmp/astatus" && ok || bad "no adaptive line in the status: $(cat "$tmp/astatus")"
browse "$URL/" "$tmp/page-adaptive.html" "$art/page-adaptive.png" && ok || bad "chromium (adaptive scan)"
console_clean "$tmp/page-adaptive.html.log" && ok || bad "console (adaptive): $(grep CONSOLE "$tmp/page-adaptive.html.log")"
grep -Eq 'id="adaptive">[1-9][0-9]* rounds, worst relative std sigma [0-9.e-]+ \(target 0.00012\); (target met|cap reached)' \
    "$tmp/page-adaptive.html" && ok || bad "no adaptive line on the page: $(grep -o 'id="adaptive">[^<]*' "$tmp/page-adaptive.html")"
"$G" scan export "$id" --format ssdd --dir glass-air -o "$tmp/face2.ssdd" || bad "SSDD download after the refit"
kill -TERM $pid
wait $pid
[ $? -eq 0 ] && ok || bad "goniod did not stop cleanly on SIGTERM: $(tail -3 "$tmp/goniod.log")"
# gonio export: the same files from the database, no daemon, the database
# not written (SQLite may add a WAL reader's -shm beside it); the adaptive
# scan's points (a place read again) fit again
sum=$(sha256sum <"$tmp/goniolab-mock.db")
mkdir "$tmp/x"
"$G" export "$id" --db "$tmp/goniolab-mock.db" --out "$tmp/x" >"$tmp/xout" 2>"$tmp/err" && ok || bad "export: $(cat "$tmp/err")"
cmp -s "$tmp/x/scan$id-points.csv" "$tmp/points.csv" && ok || bad "export's points differ from the API's"
xs=$(grep -- '-glass-air.ssdd$' "$tmp/xout")
[ -n "$xs" ] && cmp -s "$xs" "$tmp/face2.ssdd" && ok || bad "export's SSDD differs from the API's: $(cat "$tmp/xout")"
[ "$(wc -l <"$tmp/xout")" -eq 9 ] && [ "$(stat -c %a "$tmp/x/scan$id-fit.json")" = "$(printf '%o' $((0666 & ~$(umask))))" ] &&
    grep -q '"cauchy"' "$tmp/x/scan$id-fit.json" && head -n 1 "$tmp/x/scan$id-curves.csv" | grep -q "^side,theta_i,theta_s,measured,simulated,std$" &&
    ok || bad "export's files: $(cat "$tmp/xout"; ls -l "$tmp/x")"
"$G" export "$id" --db "$tmp/goniolab-mock.db" --out "$tmp/x" 2>"$tmp/err"
[ $? -eq 1 ] && grep -q "scan$id-points.csv exists (--force writes over it)" "$tmp/err" && ok || bad "export over a file: $(cat "$tmp/err")"
"$G" export "$id" --db "$tmp/goniolab-mock.db" --out "$tmp/x" --force >/dev/null && ok || bad "export --force"
"$G" export "$aid" --db "$tmp/goniolab-mock.db" --out "$tmp/x" >/dev/null &&
    "$G" fit --data "$tmp/x/scan$aid-points.csv" --model gauss --hybrid off >"$tmp/afit" 2>&1 && ok ||
    bad "the adaptive scan's exported points do not fit: $(tail -2 "$tmp/afit")"
"$G" export 999 --db "$tmp/goniolab-mock.db" --out "$tmp/x" 2>"$tmp/err"
[ $? -eq 2 ] && grep -q "no scan 999 in" "$tmp/err" && ok || bad "export of no scan: $(cat "$tmp/err")"
"$G" export "$id" --db "$tmp/none.db" 2>"$tmp/err"
[ $? -eq 2 ] && [ ! -e "$tmp/none.db" ] && ok || bad "export of a missing database: $(cat "$tmp/err")"
"$G" export x1 --db "$tmp/goniolab-mock.db" 2>"$tmp/err"
[ $? -eq 2 ] && grep -q "ID must be a scan number" "$tmp/err" && ok || bad "export x1: $(cat "$tmp/err")"
[ "$(sha256sum <"$tmp/goniolab-mock.db")" = "$sum" ] && ok || bad "export changed the database"
summary e2e
