#!/usr/bin/env bash
# one.sh VARIANT CASE IDX OUTDIR: a fresh process (odd IDX under gdb: a native backtrace on a
# crash), faulthandler on, a fresh persistent-cache folder (compile-and-write, as the CI workers).
v=$1; c=$2; i=$3; out=$4
d=$(mktemp -d /tmp/crashrepro.XXXX)
cd /work/wt/crash
log=$out/$v-$c-$i.log
gdb=()
if [ "${GDB:-1}" = 1 ] && [ $((i % 2)) = 1 ]; then
  gdb=(gdb -q -batch -ex "set pagination off" -ex "handle SIGPIPE nostop noprint" -ex run
       -ex "echo ===BT===\n" -ex "bt 80" -ex "info threads" --args)
fi
start=$(date +%s.%N)
JAX_PLATFORMS=cpu JAX_COMPILATION_CACHE_DIR=$d JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS=0 PYTHONPATH=$PWD \
  nice -n 15 "${gdb[@]}" /work/main/.venv/bin/python -X faulthandler repro/compile_one.py "$c" "$v" >"$log" 2>&1
rc=$?
end=$(date +%s.%N)
if grep -q "received signal\|Fatal Python" "$log"; then st=CRASH; elif grep -q " ok " "$log"; then st=OK; else st=FAIL; fi
echo "$v $c $i $st rc=$rc $(echo "$end - $start" | bc) $(cut -d' ' -f1 /proc/loadavg)" >> "$out/summary.txt"
rm -rf "$d"
