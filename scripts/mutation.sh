#!/usr/bin/env bash
# Mutation testing of the pure modules with mutmut 3 (docs/reliability.md, "Mutation testing").
#
#   scripts/mutation.sh                      # every module below, smallest first
#   scripts/mutation.sh sweep/stats.py features/points.py    # some of them
#   scripts/mutation.sh --report             # only print the scores of what was run so far
#   scripts/mutation.sh --all features/points.py   # re-test every mutant, killed ones too
#
# Without --all a run tests only the mutants not killed yet (unchecked ones and survivors), so
# after adding a test, running the script again re-tests just the survivors.
#
# mutmut copies src/lapservo into mutants/ (git-ignored), mutates the files of
# [tool.mutmut] only_mutate (pyproject.toml), runs the selected fast-tier tests (-m "not slow")
# once with every function instrumented to learn which test calls which function, then runs,
# for each mutant, only the tests that call the mutated function (in a fork of a warmed-up
# pytest). Results are cached in mutants/: a second run re-tests only what changed.
#
# Tests selected per module (their union is pytest_add_cli_args_test_selection in
# pyproject.toml; mutmut narrows it further to the tests that reach each function):
#   features/            tests/core/test_features.py, test_hardened_math.py, test_control.py,
#                        test_properties_features.py, test_mutants_features.py, test_mutants_pure.py
#   control/             tests/core/test_control.py, test_servo.py, test_controllers_trocar.py,
#                        test_hardened_math.py, test_pinned_metrics.py, test_mutants_control.py,
#                        test_mutants_pure.py
#   sweep/stats.py       tests/test_sweep.py (its fast tests), tests/core/test_mutants_pure.py
#   loop/health.py       tests/core/test_pinned_metrics.py, test_mutants_health.py
#   loop/frame_metrics.py  tests/core/test_pinned_metrics.py, test_mutants_pure.py
#   schema.py            tests/test_config_tree.py, tests/core/test_properties_config.py,
#                        test_mutants_schema.py
#   scenario.py          tests/env/test_scenario.py, tests/core/test_pinned_metrics.py,
#                        tests/loop/test_occluder_draws.py
#   trajectory.py        tests/core/test_trajectory.py, tests/env/test_scenario.py
#
# The cores are shared: one mutant at a time (MUTMUT_CHILDREN, default 1). Score = (killed +
# timeout) / mutants checked; "no tests" and "survived" count against it.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
MUTMUT=${MUTMUT:-$(dirname "$PY")/mutmut}
export MUJOCO_GL=${MUJOCO_GL:-egl}
unset PYTHONPATH  # mutmut puts mutants/src first on sys.path itself

# Smallest first (mutants per module, measured): a partial run still gives whole modules.
ALL=(control/config.py loop/frame_metrics.py features/points.py features/_checks.py
     sweep/stats.py control/fusion.py control/weights.py loop/health.py control/ibvs.py
     features/lines.py scenario.py schema.py trajectory.py control/controllers.py
     features/moments.py control/weighted_ls.py)

report_only=0
retest=0
case "${1:-}" in
  --report) report_only=1; shift ;;
  --all) retest=1; shift ;;
esac
mods=("$@")
[ ${#mods[@]} -gt 0 ] || mods=("${ALL[@]}")

globs=()
for m in "${mods[@]}"; do
  case "$m" in
    *.py) ;;
    *) echo "mutation.sh: '$m' is not a module path like features/points.py; allowed: ${ALL[*]}" >&2
       exit 2 ;;
  esac
  [ -f "src/lapservo/$m" ] || { echo "mutation.sh: no file src/lapservo/$m" >&2; exit 2; }
  mod=${m%.py}
  globs+=("lapservo.${mod//\//.}.*")
done

if [ $report_only = 0 ]; then
  mkdir -p mutants
  names=("${globs[@]}")
  if [ "$retest" = 0 ] && [ -f mutants/mutmut-stats.json ]; then
    # Only what is not killed yet: the unchecked mutants and the survivors (new tests may kill
    # them now). A run that was stopped goes on where it stopped.
    mapfile -t names < <("$MUTMUT" results --all true 2>/dev/null \
      | "$PY" scripts/mutation_report.py --pending "${globs[@]}")
    [ ${#names[@]} -gt 0 ] || { echo "nothing left to test in: ${mods[*]} (--all re-tests)"; }
  fi
  if [ ${#names[@]} -gt 0 ]; then
    # The spinner redraws with \r: keep only the final lines in the log.
    "$MUTMUT" run --max-children "${MUTMUT_CHILDREN:-1}" "${names[@]}" 2>&1 \
      | tr '\r' '\n' | grep -v -E '^[⠋⠙⠹⠸⠼⠴⠦⠧⠇⠏]' > mutants/mutation.log || {
        tail -40 mutants/mutation.log; exit 1; }
  fi
fi

"$MUTMUT" results --all true 2>/dev/null | "$PY" scripts/mutation_report.py "${globs[@]}"
