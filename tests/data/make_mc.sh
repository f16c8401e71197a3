#!/bin/sh
# Regenerates the Monte Carlo fixtures of test_select: measurements of a
# pure gauss and a pure cauchy plate that the fast engine did not make
# (the mc engine, photon by photon; its std per point is the noise, about
# 0.5 % of the value in the lobes). Deterministic for a given seed.
set -e
cd "$(dirname "$0")"
gonio=${GONIO:-../../build/gonio}
for spec in gauss:sigma=8 cauchy:gamma=5; do
    name=mc_$(echo "$spec" | sed 's/[:=]/_/g').csv
    "$gonio" sim --ndf "$spec" --incidence 0,30,60 --angles -88:88:2 --sides T,R \
        --engine mc --samples 40000 --seed 11 > "$name"
done
