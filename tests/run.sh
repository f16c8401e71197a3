#!/bin/sh
# Runs every test binary in the release and the sanitizer build (the two
# side by side), then the
# CLI checks, and ends with one line "N passed, N failed" of its own (cmocka
# prints its summaries on stderr, where they can interleave).
pass=0
fail=0
export ASAN_OPTIONS="${ASAN_OPTIONS:-detect_leaks=1:abort_on_error=0}"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}"
out_dir=$(mktemp -d)
trap 'rm -rf "$out_dir"' EXIT

# One test binary of one build: its output, exit code and seconds into
# $out_dir/NAME.{out,rc,secs}.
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
    t0=$(date +%s)
    GONIO_TEST_LIGHT=$light GONIOD="$build/goniod" ASAN_OPTIONS="$ASAN_OPTIONS$asan_extra" $wrap "$build/tests/$t" \
        >"$out_dir/$tag.out" 2>&1
    echo $? >"$out_dir/$tag.rc"
    echo $(($(date +%s) - t0)) >"$out_dir/$tag.secs"
}

report() {
    bin=$1
    tag=$2
    out=$(cat "$out_dir/$tag.out")
    rc=$(cat "$out_dir/$tag.rc")
    n=$(printf '%s\n' "$out" | sed -n 's/^\[  PASSED  \] \([0-9]*\) test.*/\1/p' | tail -n 1)
    f=$(printf '%s\n' "$out" | sed -n 's/^\[  FAILED  \] \([0-9]*\) test.*/\1/p' | tail -n 1)
    n=${n:-0}
    f=${f:-0}
    if [ "$rc" -ne 0 ] && [ "$f" -eq 0 ]; then f=1; fi
    pass=$((pass + n))
    fail=$((fail + f))
    if [ "$rc" -eq 0 ]; then
        echo "ok   $bin ($n tests, $(cat "$out_dir/$tag.secs") s)"
    else
        echo "FAIL $bin"
        printf '%s\n' "$out" | grep -v '^\[ \(RUN\|       OK\) ' | tail -n 40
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
    out=$("$@" 2>&1)
    rc=$?
    n=$(printf '%s\n' "$out" | sed -n "s/^$label: \([0-9]*\) passed, \([0-9]*\) failed\$/\1/p")
    f=$(printf '%s\n' "$out" | sed -n "s/^$label: \([0-9]*\) passed, \([0-9]*\) failed\$/\2/p")
    pass=$((pass + ${n:-0}))
    fail=$((fail + ${f:-1}))
    if [ $rc -eq 0 ]; then echo "ok   $label checks: $* (${n:-0})"; else
        echo "FAIL $label checks: $*"
        printf '%s\n' "$out" | grep -i fail
    fi
}
for g in "$GONIO" "$GONIO_ASAN"; do
    GONIO="$g" script cli sh tests/cli_test.sh
done
script install sh tests/install_test.sh
B=build script e2e sh tests/e2e_test.sh
B=build script demo sh tests/demo_test.sh
BF=build/fuzz script fuzz sh tests/fuzz/run.sh
echo "$pass passed, $fail failed"
[ "$fail" -eq 0 ]
