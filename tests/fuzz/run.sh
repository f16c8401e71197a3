#!/bin/sh
# Runs the libFuzzer targets (BF=build/fuzz): each over its seeds (those in
# tests/fuzz/seeds/TARGET plus files of the project that are valid inputs
# already) and then RUNS mutations from a fixed seed, new inputs kept in a
# scratch corpus; a crash leaves its input in $BF/artifacts/. make test
# uses 20000 runs per target, make fuzz a time per target (FUZZ_SECONDS).
# Ends with "fuzz: N passed, N failed".
BF=${BF:-build/fuzz}
RUNS=${RUNS:-20000}
SECONDS_EACH=${FUZZ_SECONDS:-0}
. tests/checks.sh
mkdir -p "$BF/artifacts"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

# a USBTMC DEV_DEP_MSG_IN answer (bTag $1, "1.5E-03\n", EOM), as the meter sends it
tmc_answer() { printf "\002\\$(printf %03o "$1")\\$(printf %03o $((255 - $1)))\000\010\000\000\000\001\000\000\0001.5E-03\n"; }

seeds() { # TARGET DIR
    [ -d "tests/fuzz/seeds/$1" ] && cp "tests/fuzz/seeds/$1"/* "$2"/
    case $1 in
    config) cp daemon/mocklab.ini "$2/mocklab.ini"; cp daemon/goniod.ini.example "$2/example.ini" ;;
    request) cp scenes/demo-scan.json "$2/demo.json"; cp tests/e2e-scan.json "$2/e2e.json" ;;
    usbtmc) { printf '\100'; tmc_answer 2; tmc_answer 4; } >"$2/whole"; { printf '\002'; tmc_answer 2; tmc_answer 4; } >"$2/pieces" ;;
    esac
}

for t in config request csv ndf usbtmc http; do
    corpus=$tmp/$t
    mkdir -p "$corpus"
    seeds "$t" "$corpus"
    if [ "$SECONDS_EACH" -gt 0 ]; then limit="-max_total_time=$SECONDS_EACH"; else limit="-runs=$RUNS"; fi
    # the scratch corpus first: libFuzzer writes new inputs into the first directory
    "$BF/fuzz_$t" $limit -seed=1 -max_len=8192 -timeout=20 -print_final_stats=1 \
        -artifact_prefix="$BF/artifacts/$t-" "$corpus" >"$tmp/$t.log" 2>&1
    rc=$?
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$tmp/$t.log")
    cov=$(grep -a -o 'cov: [0-9]*' "$tmp/$t.log" | tail -n 1)
    if [ $rc -eq 0 ]; then
        ok
        echo "fuzz_$t: $execs inputs, $cov"
    else
        # the log holds the daemon's lines too, and may hold bytes that make
        # grep call it binary (and print nothing): -a, printable only; each
        # line marked, since tests/run.sh shows only lines that say "fail"
        cp "$tmp/$t.log" "$BF/artifacts/$t.log"
        bad "fuzz_$t (exit $rc), its log in $BF/artifacts/$t.log ends:"
        grep -a -v -E '^#[0-9]+[[:space:]]+(NEW|REDUCE|pulse)|^[[:space:]]+NEW_FUNC' "$tmp/$t.log" | tail -n 40 |
            tr -cd '\11\12\40-\176' | sed 's/^/  failed fuzz_'"$t"' | /'
    fi
done
summary fuzz
