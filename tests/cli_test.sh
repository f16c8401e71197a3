#!/bin/sh
# CLI checks for gonio (GONIO=path): good runs print CSV, every bad option
# or value exits 2 with one message on stderr and nothing on stdout.
G=${GONIO:-build/gonio}
. tests/checks.sh
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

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

# the fast engine's multiple scattering (correlated shadowing chosen): more light than single scattering
"$G" sim --ndf ggx:alpha=0.6 --incidence 0 --angles 30 --sides R --scattering multiple >"$tmp/m1" 2>"$tmp/err" &&
    "$G" sim --ndf ggx:alpha=0.6 --incidence 0 --angles 30 --sides R --shadowing correlated >"$tmp/s1" 2>>"$tmp/err"
if [ $? -eq 0 ] && awk -F, 'NR == 2 { m = $4 } END { if (!(m > 0)) exit 1 }' "$tmp/m1" &&
    [ "$(awk -F, 'NR == 2 { print ($4 > 5 * s) }' s="$(awk -F, 'NR == 2 { print $4 }' "$tmp/s1")" "$tmp/m1")" = 1 ]; then ok; else
    bad "fast multiple scattering: $(cat "$tmp/m1" "$tmp/s1" "$tmp/err")"; fi
# multiple scattering with separable shadowing: refused with the reason
"$G" sim --incidence 0 --angles 30 --scattering multiple --shadowing separable >"$tmp/out" 2>"$tmp/err"
if [ $? -ne 0 ] && [ ! -s "$tmp/out" ] && grep -q "needs correlated shadowing" "$tmp/err"; then ok; else
    bad "multiple with separable shadowing: $(cat "$tmp/err")"; fi
# a lobe for the path-series engine, which has single scattering only: refused with the reason
"$G" sim --ndf gauss:sigma=0.5 --incidence 0 --angles 30 --scattering multiple >"$tmp/out" 2>"$tmp/err"
if [ $? -eq 1 ] && [ ! -s "$tmp/out" ] && grep -q "path-series engine, which models single scattering only" "$tmp/err"; then ok; else
    bad "narrow lobe with multiple scattering: $(cat "$tmp/err")"; fi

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

# gonio fit: sim output is valid input; the outputs appear and agree
"$G" sim --ndf gauss:sigma=7 --incidence 0,40 --angles -80:80:4 >"$tmp/m.csv"
"$G" fit --data "$tmp/m.csv" --model gauss --hybrid off --json "$tmp/f.json" --curves "$tmp/f.csv" \
    --ssdd "$tmp/face.ssdd" --zemax "$tmp/face" >"$tmp/out" 2>"$tmp/err"
if [ $? -eq 0 ] && grep -q "^status      converged" "$tmp/out" && grep -q '"status": "converged"' "$tmp/f.json"; then ok; else
    bad "fit round trip: $(cat "$tmp/out" "$tmp/err")"; fi
grep -q '"sigma"' "$tmp/f.json" && awk '/"sigma"/ { getline; v = $2 + 0; exit !(v > 6.99 && v < 7.01) }' "$tmp/f.json" &&
    ok || bad "fit recovers sigma: $(grep -A1 sigma "$tmp/f.json")"
[ "$(head -n 1 "$tmp/f.csv")" = "side,theta_i,theta_s,measured,simulated,std" ] && [ "$(wc -l <"$tmp/f.csv")" -eq "$(wc -l <"$tmp/m.csv")" ] &&
    ok || bad "fit curves csv"
for f in face-air.ssdd face-glass.ssdd face-air-brdf.bsdf face-air-btdf.bsdf face-glass-brdf.bsdf face-glass-btdf.bsdf; do
    [ -s "$tmp/$f" ] && ok || bad "fit export $f missing"
done
head -n 1 "$tmp/face-air.ssdd" | grep -q "^VERSION 0.2" && ok || bad "ssdd header"

# a CSV is a set: the same points shuffled (T and R interleaved, incidences
# mixed, angles in no order) read as the same points and fit to the same
# result, curves file included (it lists the points as read); the check
# after the shuffle makes sure it did interleave
{ head -n 1 "$tmp/m.csv"; awk 'BEGIN { srand(11) } NR > 1 { print rand() "\t" $0 }' "$tmp/m.csv" | sort -n | cut -f 2-; } >"$tmp/shuf.csv"
awk -F, 'NR > 2 && $1 != s { sides++ } NR > 2 && $2 != i { incs++ } NR > 2 && $2 == i && $1 == s && $3 < a { back++ }
    NR > 1 { s = $1; i = $2; a = $3 } END { exit !(sides > 50 && incs > 50 && back > 10) }' "$tmp/shuf.csv" &&
    ok || bad "the shuffled CSV is not interleaved"
"$G" fit --data "$tmp/shuf.csv" --model gauss --hybrid off --json "$tmp/shuf.json" --curves "$tmp/shuf-c.csv" >"$tmp/out" 2>"$tmp/err"
if [ $? -eq 0 ] && cmp -s "$tmp/f.csv" "$tmp/shuf-c.csv" &&
    [ "$(grep -v time_ms "$tmp/f.json")" = "$(grep -v time_ms "$tmp/shuf.json")" ]; then ok; else
    bad "interleaved CSV: $(cat "$tmp/err"; diff "$tmp/f.json" "$tmp/shuf.json" | head -n 6)"; fi
# only a true duplicate is refused: same side, incidence and angle as parsed
# (30.0 = 30, 1.2e1 = 12), the first repeat in the file named with its original
printf 'side,theta_i,theta_s,bsdf\nR,0,-5,0.1\nT,0,-5,0.2\nT,30,10,0.3\nT,30,12,0.4\nR,30,12,0.1\nT,0,0,0.5\nR,0,0,9\nT,30,14,0.3\nT,0,5,0.2\nR,0,5,0.1\nT,30.0,1.2e1,0.5\nR,30,14,0.1\nR,0,-5,0.1\n' >"$tmp/dup.csv"
expect_exit2 fit --data "$tmp/dup.csv"
grep -q "dup.csv:12: duplicate of line 5: T at 30 deg, theta_s 12 deg" "$tmp/err" && ok || bad "duplicate: $(cat "$tmp/err")"
# --scattering auto fits both face models and keeps the one the BIC prefers, both chi2 reported; the exports
# say which (a plumbing check: these data are the fast engine's own, single and multiple)
expect_exit2 sim --scattering auto
"$G" sim --ndf ggx:alpha=0.5 --scattering multiple --incidence 0,40 --angles -80:80:4 >"$tmp/ms.csv" &&
    "$G" fit --data "$tmp/ms.csv" --model ggx --hybrid off --scattering auto --json "$tmp/fm.json" --zemax "$tmp/fm" \
        >"$tmp/out" 2>"$tmp/err"
if [ $? -eq 0 ] && grep -q '"scattering": "multiple"' "$tmp/fm.json" && grep -q '"tried"' "$tmp/fm.json" &&
    grep -q "^face        scattering multiple, shadowing correlated (auto, by BIC: single chi2 .* multiple chi2" "$tmp/out" &&
    grep -q "scattering multiple, shadowing correlated" "$tmp/fm-air-brdf.bsdf"; then ok; else
    bad "fit --scattering auto of multiple-scattering data: $(cat "$tmp/out" "$tmp/err")"; fi
"$G" fit --data "$tmp/m.csv" --model gauss --hybrid off --scattering auto --json "$tmp/fs.json" >"$tmp/out" 2>"$tmp/err"
if [ $? -eq 0 ] && grep -q '"scattering": "single"' "$tmp/fs.json" && grep -q '"tried"' "$tmp/fs.json"; then ok; else
    bad "fit --scattering auto of single-scattering data: $(cat "$tmp/out" "$tmp/err")"; fi
sed 's/^T,30.0,1.2e1,/T,30,12.000001,/' "$tmp/dup.csv" | sed '$d' >"$tmp/near.csv"
"$G" fit --data "$tmp/near.csv" --model gauss --hybrid off >"$tmp/out" 2>"$tmp/err"
[ $? -ne 2 ] && ok || bad "12.000001 deg is another angle than 12: $(cat "$tmp/err")"
# a place read again (an adaptive scan's points CSV) is another point under
# another reading number; the same reading twice is a duplicate
awk -F, 'NR == 1 { print $0 ",reading"; next } { print $0 ",1" } NR == 2 { again = $0 }
         END { split(again, f, ","); v = f[4]; f[4] = v * 1.001; print f[1] "," f[2] "," f[3] "," f[4] ",2";
               print f[1] "," f[2] "," f[3] "," v * 0.999 ",3" }' "$tmp/m.csv" >"$tmp/again.csv"
"$G" fit --data "$tmp/again.csv" --model gauss --hybrid off --curves "$tmp/again-c.csv" >"$tmp/out" 2>"$tmp/err"
if [ $? -eq 0 ] && grep -q "^status      converged" "$tmp/out" &&
    [ "$(wc -l <"$tmp/again-c.csv")" -eq $(($(wc -l <"$tmp/m.csv") + 2)) ]; then ok; else
    bad "readings again: $(cat "$tmp/err"; wc -l "$tmp/again-c.csv" "$tmp/m.csv")"; fi
n_again=$(wc -l <"$tmp/again.csv")
tail -n 2 "$tmp/again.csv" | head -n 1 >>"$tmp/again.csv"
expect_exit2 fit --data "$tmp/again.csv"
grep -q "again.csv:$((n_again + 1)): duplicate of line $((n_again - 1)): .*, reading 2" "$tmp/err" && ok ||
    bad "same reading twice: $(cat "$tmp/err")"
printf 'side,theta_i,theta_s,bsdf,reading\nT,0,0,0.5,0\n' >"$tmp/r0.csv"
expect_exit2 fit --data "$tmp/r0.csv"
grep -q "r0.csv:2: reading = 0 is not a whole number from 1" "$tmp/err" && ok || bad "reading 0: $(cat "$tmp/err")"

# bad data: a message naming the line, exit 2
printf 'side,theta_i,theta_s\nT,0,1\n' >"$tmp/d1.csv"
expect_exit2 fit --data "$tmp/d1.csv"
grep -q "d1.csv:1" "$tmp/err" && grep -q "bsdf" "$tmp/err" && ok || bad "missing column: $(cat "$tmp/err")"
printf 'side,theta_i,theta_s,bsdf\nT,0,1,0.5\nT,0,2,nan\n' >"$tmp/d2.csv"
expect_exit2 fit --data "$tmp/d2.csv"
grep -q "d2.csv:3" "$tmp/err" && ok || bad "nan: $(cat "$tmp/err")"
printf 'side,theta_i,theta_s,bsdf\nT,-5,1,0.5\n' >"$tmp/d3.csv"
expect_exit2 fit --data "$tmp/d3.csv"
grep -q "d3.csv:2" "$tmp/err" && ok || bad "negative incidence: $(cat "$tmp/err")"
printf 'side,theta_i,theta_s,bsdf\nT,0,1,0.5\nT,0,2,0.4\nR,30,2,0.3\nR,30,3,0.3\n' >"$tmp/d5.csv"
expect_exit2 fit --data "$tmp/d5.csv" --sides T
grep -q "d5.csv:4" "$tmp/err" && grep -q "30 deg" "$tmp/err" && ok || bad "incidence without points: $(cat "$tmp/err")"
: >"$tmp/d6.csv"
expect_exit2 fit --data "$tmp/d6.csv"
grep -q "empty" "$tmp/err" && ok || bad "empty file: $(cat "$tmp/err")"
printf 'side,theta_i,theta_s,bsdf\nT,0,1,0.5,7\n' >"$tmp/d7.csv"
expect_exit2 fit --data "$tmp/d7.csv"
printf 'side,theta_i,theta_s,bsdf\nX,0,1,0.5\n' >"$tmp/d8.csv"
expect_exit2 fit --data "$tmp/d8.csv"
printf 'side,theta_i,theta_s,bsdf,std\nT,0,1,0.5,-1\n' >"$tmp/d9.csv"
expect_exit2 fit --data "$tmp/d9.csv"
printf 'side,theta_i,theta_s,bsdf,std\nT,0,1,-0.5,0.001\n' >"$tmp/d10.csv"
expect_exit2 fit --data "$tmp/d10.csv"
grep -q "beyond 5 std" "$tmp/err" && ok || bad "strongly negative bsdf: $(cat "$tmp/err")"
# below zero within 5 std is noise and fits as 0; further below is refused
# with its line (the rule of fit_reading, goniod's too). std 0.001 for all:
# theta_s 50 at -4.9 std, then theta_s 56 at -5.1 std (line 60)
"$G" sim --incidence 0 --angles -60:60:2 | awk -F, 'NR == 1 { print $0 ",std"; next }
    { v = ($3 == 50) ? -0.0049 : $4; print $1 "," $2 "," $3 "," v ",0.001" }' >"$tmp/d11.csv"
"$G" fit --data "$tmp/d11.csv" --model gauss --hybrid off --curves "$tmp/d11-c.csv" >"$tmp/out" 2>"$tmp/err"
[ $? -ne 2 ] && grep -q '^T,0,50,0,' "$tmp/d11-c.csv" && ok || bad "-4.9 std: $(cat "$tmp/err")"
awk -F, '$3 == 56 { $4 = -0.0051 } 1' OFS=, "$tmp/d11.csv" >"$tmp/d12.csv"
expect_exit2 fit --data "$tmp/d12.csv"
grep -q "d12.csv:60: bsdf = -0.0051 is negative beyond 5 std" "$tmp/err" && ok || bad "-5.1 std: $(cat "$tmp/err")"
expect_exit2 fit --data "$tmp/missing.csv"
expect_exit2 fit
expect_exit2 fit --data "$tmp/m.csv" --model lorentz
# the family names come from one table (sim/families.c): the refusals of an
# unknown one list its names, and so do the usage texts
families="gauss, cauchy, beckmann, ggx"
grep -qF "($families)" "$tmp/err" && ok || bad "--model lorentz does not list the families: $(cat "$tmp/err")"
expect_exit2 sim --ndf lorentz:gamma=2
grep -qF "$families" "$tmp/err" && ok || bad "--ndf lorentz does not list the families: $(cat "$tmp/err")"
"$G" fit --help | grep -qF -- "--model auto|gauss|cauchy|beckmann|ggx]" && ok || bad "gonio fit --help lacks the families"
"$G" scan --help | grep -qF -- "--model auto|gauss|cauchy|beckmann|ggx]" && ok || bad "gonio scan --help lacks the families"
expect_exit2 fit --data "$tmp/m.csv" --hybrid 99
expect_exit2 fit --data "$tmp/m.csv" --residual cubic
expect_exit2 fit --data "$tmp/m.csv" --ndf gauss:sigma=3
expect_exit2 fit --data "$tmp/m.csv" --n 0.5

summary cli
