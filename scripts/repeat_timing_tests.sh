#!/usr/bin/env bash
# Run the real-time checks (`pytest -m timing`) N times in a row while a busy loop keeps one core
# busy (issue 13's load), and print one line per run and a count. Usage:
#   scripts/repeat_timing_tests.sh [N=20]
set -u
n="${1:-20}"
python="${PYTHON:-.venv/bin/python}"
"$python" -c "while True: pass" &
burner=$!
trap 'kill $burner 2>/dev/null' EXIT
passed=0
for i in $(seq 1 "$n"); do
  start=$(date +%s.%N)
  if "$python" -m pytest -q -p no:cacheprovider -m timing >/tmp/timing_run_$$.log 2>&1; then
    passed=$((passed + 1)); verdict=pass
  else
    verdict=FAIL; tail -20 /tmp/timing_run_$$.log
  fi
  printf 'run %2d: %s (%s) %.1f s\n' "$i" "$verdict" "$(tail -1 /tmp/timing_run_$$.log)" "$(echo "$(date +%s.%N) - $start" | bc)"
done
rm -f /tmp/timing_run_$$.log
echo "$passed of $n runs passed under one busy core"
[ "$passed" -eq "$n" ]
