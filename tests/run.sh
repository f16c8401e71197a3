#!/bin/sh
# Runs every test binary in the release and the sanitizer build (the two
# side by side), then the shell checks, and ends with the slowest cases and
# one line "N passed, N failed" of its own. Each cmocka program reports in
# JUnit XML (CMOCKA_MESSAGE_OUTPUT=xml: the cases with their times, cmocka's
# own summary lines on stderr could interleave); every case is printed with
# its time, and build/test-report.xml gathers them all for CI tools
# (build/test-reports/ keeps one file per program and build).
pass=0
fail=0
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
out_dir=$(mktemp -d)
trap 'rm -rf "$out_dir"' EXIT
reports=build/test-reports
rm -rf "$reports"
mkdir -p "$reports"
: >"$out_dir/cases"
: >"$out_dir/suites"

# One test binary of one build: its output, exit code and seconds into
# $out_dir/TAG.{out,rc,secs}, its cases into $reports/TAG_NAME.xml.
run_one() {
    build=$1
    t=$2
    tag=$3
    # the sanitizer build runs every test on lighter data (see README)
    if [ "$build" = build/asan ]; then light=1; else light=; fi
    # the emulated-device tests need umockdev's preload library, which
    # loads before ASan's runtime (hence verify_asan_link_order=0)
    case "$t" in
    test_emu_*) wrap="umockdev-wrapper"; asan_extra=":verify_asan_link_order=0" ;;
    *) wrap=""; asan_extra="" ;;
    esac
    xml="$reports/${tag}_$t.xml"
    rm -f "$xml" # cmocka writes to stderr instead of an existing file
    t0=$(date +%s)
    CMOCKA_MESSAGE_OUTPUT=xml CMOCKA_XML_FILE="$xml" GONIO_TEST_LIGHT=$light GONIOD="$build/goniod" \
        ASAN_OPTIONS="$ASAN_OPTIONS$asan_extra" $wrap "$build/tests/$t" >"$out_dir/$tag.out" 2>&1
    echo $? >"$out_dir/$tag.rc"
    echo $(($(date +%s) - t0)) >"$out_dir/$tag.secs"
}

# The cases of one JUnit file, a line each: status, seconds, name.
cases_of() {
    awk '/<testcase /{ n = $0; sub(/.*name="/, "", n); sub(/".*/, "", n);
                       tm = $0; sub(/.*time="/, "", tm); sub(/".*/, "", tm); st = "ok" }
         /<failure|<error/ { st = "FAIL" }
         /<skipped/ { st = "skip" }
         /<\/testcase>/ { print st, tm, n }' "$1"
}

# The failure messages of one JUnit file, under their cases' names.
failures_of() {
    awk '/<testcase / { n = $0; sub(/.*name="/, "", n); sub(/".*/, "", n) }
         /<failure/ { inf = 1; print "  " n ":" }
         inf { l = $0; sub(/.*CDATA\[/, "", l); sub(/^ *<failure>/, "", l)
               if (l ~ /\]\]>|<\/failure>/) { sub(/(\]\]>)?<\/failure>.*/, "", l); inf = 0 }
               print "    " l }' "$1"
}

report() {
    bin=$1
    tag=$2
    t=${bin##*/}
    xml="$reports/${tag}_$t.xml"
    rc=$(cat "$out_dir/$tag.rc")
    n=0
    f=0
    if [ -s "$xml" ]; then
        cases_of "$xml" >"$out_dir/$tag.cases"
        n=$(grep -c '^ok ' "$out_dir/$tag.cases")
        f=$(grep -c '^FAIL ' "$out_dir/$tag.cases")
        sed "s|<testsuite name=\"[^\"]*\"|<testsuite name=\"$bin\"|" "$xml" |
            sed -n '/<testsuite /,/<\/testsuite>/p' >>"$out_dir/suites"
    else
        : >"$out_dir/$tag.cases" # no report: it died before the end of its cases
    fi
    if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi
    pass=$((pass + n))
    fail=$((fail + f))
    if [ "$rc" -eq 0 ]; then
        echo "ok   $bin ($n tests, $(cat "$out_dir/$tag.secs") s)"
    else
        echo "FAIL $bin"
    fi
    awk '{ printf "       %-4s %8.3f s  %s\n", $1, $2, $3 }' "$out_dir/$tag.cases"
    awk -v b="$bin" '{ print $2, b, $3 }' "$out_dir/$tag.cases" >>"$out_dir/cases"
    if [ "$rc" -ne 0 ]; then
        [ -s "$xml" ] && failures_of "$xml"
        grep -v '^\[ \(RUN\|       OK\) ' "$out_dir/$tag.out" | tail -n 40
    fi
}

# The two builds of a test run side by side (the machines have two cores;
# every test uses its own temporary files and ephemeral ports).
for t in "$@"; do
    run_one build "$t" rel &
    run_one build/asan "$t" asan
    wait
    report "build/tests/$t" rel
    report "build/asan/tests/$t" asan
done
# A shell check that ends with "LABEL: N passed, N failed".
script() {
    label=$1
    shift
    t0=$(date +%s)
    out=$("$@" 2>&1)
    rc=$?
    secs=$(($(date +%s) - t0))
    n=$(printf '%s\n' "$out" | sed -n "s/^$label: \([0-9]*\) passed, \([0-9]*\) failed\$/\1/p")
    f=$(printf '%s\n' "$out" | sed -n "s/^$label: \([0-9]*\) passed, \([0-9]*\) failed\$/\2/p")
    pass=$((pass + ${n:-0}))
    fail=$((fail + ${f:-1}))
    if [ $rc -eq 0 ]; then echo "ok   $label checks: $* (${n:-0}, $secs s)"; else
        echo "FAIL $label checks: $*"
        printf '%s\n' "$out" | grep -i fail
    fi
    # one case in the JUnit report per script
    { echo "  <testsuite name=\"$label checks\" time=\"$secs\" tests=\"1\" failures=\"$([ $rc -eq 0 ] && echo 0 || echo 1)\">"
      echo "    <testcase name=\"$*\" time=\"$secs\">"
      [ $rc -eq 0 ] || echo "      <failure>${n:-0} passed, ${f:-1} failed</failure>"
      echo "    </testcase>"
      echo "  </testsuite>"; } >>"$out_dir/suites"
}
for g in "$GONIO" "$GONIO_ASAN"; do
    GONIO="$g" script cli sh tests/cli_test.sh
done
script install sh tests/install_test.sh
script layers sh tests/layers_test.sh
B=build script e2e sh tests/e2e_test.sh
B=build script browser sh tests/browser_test.sh
B=build script demo sh tests/demo_test.sh
BF=build/fuzz script fuzz sh tests/fuzz/run.sh
{ echo '<?xml version="1.0" encoding="UTF-8" ?>'; echo "<testsuites>"; cat "$out_dir/suites"; echo "</testsuites>"; } \
    >build/test-report.xml
echo "slowest cases:"
sort -rn "$out_dir/cases" | head -n 10 | awk '{ printf "  %8.3f s  %s %s\n", $1, $2, $3 }'
echo "JUnit report: build/test-report.xml"
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
