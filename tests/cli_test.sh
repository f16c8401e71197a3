#!/bin/sh
# CLI checks for gonio (GONIO=path): good runs print CSV, every bad option
# or value exits 2 with one message on stderr and nothing on stdout.
G=${GONIO:-build/gonio}
pass=0
fail=0
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }

expect_exit2() {
    "$G" "$@" >"$tmp/out" 2>"$tmp/err"
    rc=$?
    if [ $rc -eq 2 ] && [ ! -s "$tmp/out" ] && [ "$(wc -l <"$tmp/err")" -eq 1 ]; then ok; else
        bad "gonio $* -> exit $rc, stdout $(wc -c <"$tmp/out") bytes, stderr: $(cat "$tmp/err")"; fi
}

# good runs
"$G" sim --incidence 30 --angles -10:10:10 >"$tmp/out" 2>"$tmp/err"
if [ $? -eq 0 ] && [ "$(head -n 1 "$tmp/out")" = "side,theta_i,theta_s,bsdf" ] && [ "$(wc -l <"$tmp/out")" -eq 7 ]; then ok; else bad "basic sim"; fi
"$G" sim --incidence 30 --angles 0,20 --sides R --engine mc --samples 2000 >"$tmp/out" 2>&1
if [ $? -eq 0 ] && [ "$(head -n 1 "$tmp/out")" = "side,theta_i,theta_s,bsdf,std" ]; then ok; else bad "mc header"; fi
awk -F, 'NR > 1 && !($4 >= 0) { exit 1 }' "$tmp/out" && ok || bad "mc values"

# scene file, overridden by options
cat >"$tmp/s.ini" <<'INI'
[sample]
n = 1.7
[plan]
incidence = 10
angles = 0
sides = T
INI
"$G" sim --scene "$tmp/s.ini" >"$tmp/a" && "$G" sim --scene "$tmp/s.ini" --n 1.5 >"$tmp/b" && "$G" sim --n 1.5 --incidence 10 --angles 0 --sides T >"$tmp/c"
if [ "$(wc -l <"$tmp/a")" -eq 2 ] && ! cmp -s "$tmp/a" "$tmp/b" && cmp -s "$tmp/b" "$tmp/c"; then ok; else bad "scene override"; fi

# bad options and values
expect_exit2 sim --n 0.9
expect_exit2 sim --n abc
expect_exit2 sim --n
expect_exit2 sim --thickness -1
expect_exit2 sim --absorption -0.1
expect_exit2 sim --rough side
expect_exit2 sim --ndf gauss:sigma=0
expect_exit2 sim --ndf blob
expect_exit2 sim --shadowing maybe
expect_exit2 sim --incidence 90
expect_exit2 sim --incidence 10,,20
expect_exit2 sim --angles -90:90:1
expect_exit2 sim --angles 10:0:1
expect_exit2 sim --angles 0:10:0
expect_exit2 sim --sides X
expect_exit2 sim --detector 20
expect_exit2 sim --divergence -1
expect_exit2 sim --engine slow
expect_exit2 sim --samples 1.5
expect_exit2 sim --seed -3
expect_exit2 sim --bogus 1
expect_exit2 sim stray
expect_exit2 sim --scene "$tmp/missing.ini"
expect_exit2 frobnicate
printf '[sample]\nn = 1.5\ncolour = red\n' >"$tmp/bad1.ini"
expect_exit2 sim --scene "$tmp/bad1.ini"
grep -q "bad1.ini:3" "$tmp/err" && ok || bad "ini error names the line: $(cat "$tmp/err")"
printf '[plan]\nn = 1.5\n' >"$tmp/bad2.ini"
expect_exit2 sim --scene "$tmp/bad2.ini"
printf '[sample\nn = 1.5\n' >"$tmp/bad3.ini"
expect_exit2 sim --scene "$tmp/bad3.ini"
printf '[sample]\nn = 7\n' >"$tmp/bad4.ini"
expect_exit2 sim --scene "$tmp/bad4.ini"
grep -q "bad4.ini" "$tmp/err" && ok || bad "range error names the file: $(cat "$tmp/err")"

echo "cli: $pass passed, $fail failed"
[ $fail -eq 0 ]
