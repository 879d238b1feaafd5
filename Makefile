# fenics-fibers: the two commands of the README are `make demo` and `make test`.
VENV ?= .venv
PY := $(VENV)/bin/python
MPIEXEC ?= $(VENV)/bin/mpiexec
DEMO_OUT ?= demo-output

.PHONY: venv demo test test-slow benchmarks results clean

venv:
	@bash scripts/bootstrap.sh

demo: venv
	MPLBACKEND=Agg $(PY) demos/network_demo.py --out $(DEMO_OUT)
	MPLBACKEND=Agg $(MPIEXEC) -n 2 $(PY) demos/stretch_demo.py --out $(DEMO_OUT)/stretch

test: venv
	@bash scripts/run-tests.sh

test-slow: venv
	MPLBACKEND=Agg $(PY) -m pytest -q -m slow

results: venv
	@bash scripts/redraw-results.sh

clean:
	rm -rf $(DEMO_OUT) .pytest_cache
