#!/usr/bin/env bash
# The test suite: serial tests (spread over up to TEST_WORKERS processes, default: the
# number of cores, at most 4; one file per process), then MPI-marked tests on 2 ranks, then
# the junction tests on 3 ranks. Fails on any failure; pytest's "no tests collected" (5) is
# success.
set -uo pipefail
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
PY="$VENV/bin/python"
MPIEXEC=${MPIEXEC:-$VENV/bin/mpiexec}
[ -x "$MPIEXEC" ] || MPIEXEC=mpiexec
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
export OMP_NUM_THREADS=1 MPLBACKEND=Agg
status=0
# cores this process may use (not nproc: it follows OMP_NUM_THREADS, set to 1 above)
cores=$("$PY" -c 'import os; print(len(os.sched_getaffinity(0)))' 2>/dev/null || echo 1)
WORKERS=${TEST_WORKERS:-$(( cores < 4 ? cores : 4 ))}
run() {
  echo "+ $*"
  "$@"; local rc=$?
  if [ $rc -ne 0 ] && [ $rc -ne 5 ]; then status=1; fi
}
if [ "$WORKERS" -gt 1 ]; then
  run "$PY" -m pytest -q -n "$WORKERS" --dist loadfile "$@"
else
  run "$PY" -m pytest -q "$@"
fi
run "$MPIEXEC" -n 2 "$PY" -m pytest -q --with-mpi -m "mpi and not slow" -p no:cacheprovider "$@"
run "$MPIEXEC" -n 3 "$PY" -m pytest -q --with-mpi -m "mpi and not slow" -p no:cacheprovider -k "three_ranks" "$@"
exit $status
