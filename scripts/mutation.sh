#!/usr/bin/env bash
# Mutation testing of one science or safety module with mutmut 3 (issue 18; docs/testing.md).
# Slow on 2 cores, so it is not part of the default test run:
#
#   scripts/mutation.sh MODULE [mutmut run args]   e.g. scripts/mutation.sh study.stats
#   scripts/mutation.sh --list                     the modules and the tests run against each
#
# The repo is copied into build/mutation/MODULE/ (git-ignored) with a [tool.mutmut] section
# that mutates MODULE's file only and runs only the tests that exercise it; mutmut resumes
# there where it stopped. The summary (killed / survived / no tests / timeout) is printed at
# the end; `cd build/mutation/MODULE && mutmut show NAME` prints one mutant's diff.
# Tests that run the package in a child process (the crash test's fork server, CLI runs
# through subprocess) import the unmutated package, so only in-process tests are listed.
# Runs under `nice -n 10` (a shared machine). A module with numba kernels runs with
# NUMBA_DISABLE_JIT=1 so the mutated Python is what runs (and its copy loses the @njit lines,
# which mutmut would skip).
set -euo pipefail

HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PY="${PYTHON:-$HERE/../venv/bin/python}"
[ -x "$PY" ] || PY="$(command -v python3)"
MUTMUT="$(dirname "$PY")/mutmut"
[ -x "$MUTMUT" ] || MUTMUT="$(command -v mutmut)"

# MODULE -> "source file|test files (space separated)"
declare -A MODULES=(
  [kinematics]="zeno_session/kinematics.py|tests/unit/test_kinematics.py tests/unit/test_kinematics_edges.py"
  [dmp]="zeno_session/dmp.py|tests/unit/test_dmp.py tests/unit/test_dmp_oracles.py tests/unit/test_dmp_edges.py"
  [dmp.equations]="zeno_session/dmp_equations.py|tests/unit/test_dmp.py tests/unit/test_dmp_oracles.py tests/unit/test_dmp_edges.py"
  [dtw]="zeno_session/dtw.py|tests/unit/test_dtw.py tests/unit/test_dtw_edges.py"
  [dtw.kernels]="zeno_session/dtw_kernels.py|tests/unit/test_dtw.py tests/unit/test_dtw_edges.py"
  [score]="zeno_session/score.py|tests/unit/test_score.py tests/unit/test_score_edges.py tests/unit/test_behaviours.py::test_a_recording_whose_clock_does_not_start_at_0_scores_the_same tests/unit/test_behaviours.py::test_the_gap_limit_at_its_boundary_in_seconds"
  [adapt]="zeno_session/adapt.py|tests/unit/test_adapt.py tests/unit/test_adapt_edges.py"
  [rollout_params]="zeno_session/rollout_params.py|tests/unit/test_adapt.py tests/unit/test_adapt_edges.py"
  [study.stats]="zeno_session/study/stats.py|tests/unit/test_study.py tests/unit/test_study_oracles.py"
  [study.analysis]="zeno_session/study/analysis.py|tests/unit/test_study.py tests/unit/test_study_oracles.py tests/unit/test_study_analysis_edges.py"
  [robot.protocol]="zeno_session/robot/protocol.py|tests/robot/test_robot_protocol.py tests/robot/test_protocol_edges.py tests/robot/test_robot_bus.py"
  [robot.player]="zeno_session/robot/[ps][lt]*.py|tests/robot/test_robot_player.py tests/robot/test_robot_estop.py tests/robot/test_robot_limits.py tests/robot/test_robot_behaviours.py tests/robot/test_player_edges.py"  # a glob: plan.py, player.py, stream.py
  [atomic]="zeno_session/atomic.py|tests/unit/test_atomic.py tests/unit/test_atomic_edges.py tests/session/test_session.py"
  [session.store]="zeno_session/session/store.py|tests/session/test_session_store.py tests/session/test_session_store_edges.py"
)

if [ "${1:-}" = "--list" ]; then
  for m in "${!MODULES[@]}"; do echo "$m: ${MODULES[$m]}"; done | sort
  exit 0
fi
MODULE="${1:?usage: scripts/mutation.sh MODULE [mutmut run args]  (--list for the modules)}"
shift
ENTRY="${MODULES[$MODULE]:-}"
[ -n "$ENTRY" ] || { echo "error: $MODULE: not a mutation-tested module (see --list)" >&2; exit 2; }
SRC="${ENTRY%%|*}"
TESTS="${ENTRY#*|}"
existing=()
for t in $TESTS; do [ -f "$HERE/${t%%::*}" ] && existing+=("$t"); done  # a file or file::test

WORK="$HERE/build/mutation/$MODULE"
mkdir -p "$WORK"
# a fresh copy of the code and tests each run (mutmut itself remembers the results in mutants/)
rm -rf "$WORK/zeno_session" "$WORK/tests" "$WORK/assets"
cp -r "$HERE/zeno_session" "$HERE/tests" "$WORK/"
ln -sfn "$HERE/assets" "$WORK/assets"
# mutmut skips decorated functions; @njit is a no-op under NUMBA_DISABLE_JIT=1 (set below for
# such a module), so the copy drops it and the kernels are mutated as the Python that runs
for f in "$WORK"/$SRC; do if [ -f "$f" ]; then sed -i '/^@njit/d' "$f"; fi; done
# tests find ../shared/data next to the repo; mutmut runs them from WORK/mutants
[ -d "$HERE/../shared" ] && ln -sfn "$(cd "$HERE/../shared" && pwd)" "$WORK/shared"
{
  sed '/^\[tool\.mutmut\]/,/^\[/{/^\[tool\.mutmut\]/d;/^\[/!d}' "$HERE/pyproject.toml"
  echo
  echo "[tool.mutmut]"
  sed -n '/^\[tool\.mutmut\]/,/^\[/{/^\[/!p}' "$HERE/pyproject.toml" | grep -v '^\s*$' || true
  echo "only_mutate = [\"$SRC\"]"
  printf 'pytest_add_cli_args_test_selection = ['
  printf '"%s", ' "${existing[@]}"
  echo ']'
} > "$WORK/pyproject.toml"

cd "$WORK"
export PYTHONDONTWRITEBYTECODE=1
# numba kernels: run as Python so the mutated code is what runs (only for the kernels and
# their caller dtw.py: elsewhere tests of other modules would hit compiled-only paths; and
# compiled, the parallel batch kernel's thread pool does not survive mutmut's fork)
if grep -qs "numba" "$HERE"/$SRC; then export NUMBA_DISABLE_JIT=1; fi
echo "mutmut run on $SRC against ${existing[*]} (progress in $WORK/run.log)"
nice -n 10 "$MUTMUT" run --max-children "${MUTATION_JOBS:-1}" "$@" > run.log 2>&1 || {
  tail -n 20 run.log >&2; echo "error: $MODULE: mutmut run failed (see $WORK/run.log)" >&2; exit 1; }
nice -n 10 "$MUTMUT" results --all true > results.txt || true
"$PY" - "$SRC" <<'PY'
import collections, re, sys
counts = collections.Counter()
for line in open("results.txt"):
    m = re.match(r"\s*(\S+): (.+)$", line)
    if m:
        counts[m.group(2).strip()] += 1
total = sum(counts.values())
print(f"{sys.argv[1]}: {total} mutants: " + ", ".join(f"{v} {k}" for k, v in counts.most_common()))
PY
