#!/bin/bash
# Reduced matrix of the reproduction's second pass, in priority order (each batch its own call).
cd /work/wt-repro
export PYTHONPATH=/work/wt-repro
O=results/reproduction-2
C="nice -n 10 python scripts/reproduce.py --runs 10 --generations 500 --seed 0 --out $O --jobs 2 --quiet --no-figures --resume"
k() { local r=$1 s=$2 m=$3; shift 3; local out=""; for a in "$@"; do out="$out,${r}__${s}__${a}__${m}"; done; echo "${out#,}"; }
B1="$(k intended scenario2 paper nsga2-pm ms-pm nsga2-pm+printed ms-pm+printed),$(k intended scenario3 paper nsga2-pm ms-pm nsga2-pm+printed ms-pm+printed nsga2-pm+point ms-pm+point nsga2-pm+rate ms-pm+rate ansga3-pps ansga3-pps+printed)"
B2="$(k intended scenario3 paper ansga3-pps-de ansga3-pps-de-pm ansga3-pps-knee-pm ansga3-pps-de-vec ansga3-pps-knee-vec ansga3-pps-de+rate1)"
B3="$(k literal-g3 scenario3 paper ansga3-pps+point ansga3-pm+point nsga2-pm+point ms-pm+point)"
B4="$(k intended scenario3 safe pps nsga2-pm ms-pm)"
for B in "$B1" "$B2" "$B3" "$B4"; do
  echo "=== batch start $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)"
  /usr/bin/time -f "batch wall %e s, user %U s, sys %S s" $C --keys "$B"
done
echo "=== all done $(date -u +%FT%TZ)"
