#!/usr/bin/env bash
# loop.sh VARIANT N OUTDIR [PAR]: N fresh-process compiles, PAR (2) at a time, cases cycling
# sym oem sym oem tube (test_symmetry's and test_oem's crashing programs, the manifold batch).
v=$1; n=$2; out=$3; par=${4:-2}
mkdir -p $out
cases=(sym oem sym oem tube)
for i in $(seq 0 $((n - 1))); do echo "$v ${cases[$((i % 5))]} $i $out"; done | xargs -P $par -L 1 /work/wt/crash/repro/one.sh
