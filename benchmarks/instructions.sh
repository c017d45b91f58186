#!/bin/bash
# Instructions (valgrind callgrind: repeatable on a shared machine, unlike seconds) of one
# warm in-process localization of LOG on SHAPE: (three runs - one run) / 2, so that the
# imports and the profile's construction cancel. Each count takes about a minute.
#
#   bash benchmarks/instructions.sh LOG.mcap SHAPE.yaml
#
# The issue-16 cases: the two-finger logs of benchmarks/speed.py (`_log_scenarios`,
# simulate them with `tactloc simulate`) against the kidney (answers) and the limacon
# (no fit).
set -e
here=$(cd "$(dirname "$0")" && pwd)
count() {
  valgrind --tool=callgrind --callgrind-out-file=/dev/null \
    python "$here/instructions_case.py" "$1" "$2" "$3" 2>&1 | awk '/Collected/ {print $4}'
}
one=$(count "$1" "$2" 1)
three=$(count "$1" "$2" 3)
echo "$1 on $2: $(( (three - one) / 2 )) instructions per localization"
