# checks.sh - sourced by the shell checks (from the source tree's root):
# ok and bad count the checks, summary LABEL prints the last line that
# tests/run.sh reads ("LABEL: N passed, N failed") and fails if any did.
pass=0
fail=0
ok() { pass=$((pass + 1)); }
bad() { fail=$((fail + 1)); echo "FAIL: $*"; }
summary() {
    echo "$1: $pass passed, $fail failed"
    [ "$fail" -eq 0 ]
}
