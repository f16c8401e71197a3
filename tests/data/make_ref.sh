#!/bin/sh
# Regenerates the reference-solver fixture of test_select: a Beckmann
# alpha 0.3 rough-back plate (point detector, collimated beam) computed by
# tests/ref's independent solver (build/plate-ref, `make build/plate-ref`),
# which shares no code path with the fast engine's kernels. Noise is added
# by the test. Deterministic.
set -e
cd "$(dirname "$0")"
ref=${PLATE_REF:-../../build/plate-ref}
"$ref" --ndf beckmann:alpha=0.3 --incidence 0,30,60 --angles -88:88:2 --sides T,R --level 3 \
    > ref_beckmann_alpha_0.3.csv
