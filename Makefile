# The two commands of the README: `make demo` and `make test`. Each sets up .venv on a fresh
# machine that has only Python 3.11, then runs.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.stamp-install

.PHONY: setup demo test test-long bench bench-quick bench-peers bench-peers-quick clean

setup: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (Python 3.11 is required)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[test,ray]'
	@# Compile every numba kernel once now (~30-60 s; numba's on-disk cache, next to the
	@# sources): later processes load them in about a second, and the test workers do not
	@# compile the same kernels side by side.
	$(BIN)/python -c "import planner.routing, planner.robot; planner.routing.warm(); planner.robot.warm()"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/wspc validate configs/ur5_cell.toml
	$(BIN)/wspc route configs/ur5_cell.toml --from-ws 1 --to-ws 3 -o demo_route.prg --plot demo_route.png
	$(BIN)/wspc check configs/ur5_cell.toml demo_route.prg --start "#{500, 0, 0, 0, 180, 0}"

test: $(STAMP)
	HYPOTHESIS_PROFILE=ci $(BIN)/python -m pytest -q -n 2 --dist loadgroup

test-long: $(STAMP)
	HYPOTHESIS_PROFILE=long $(BIN)/python -m pytest -q -n 2 --dist loadgroup

bench: $(STAMP)
	$(BIN)/python -m benchmarks.run

bench-quick: $(STAMP)
	$(BIN)/python -m benchmarks.run --quick

# Side by side with fastpathplanning and Drake GCS (installs the optional extra `peers`).
bench-peers: $(STAMP)
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[peers]'
	$(BIN)/python -m benchmarks.peers

bench-peers-quick: $(STAMP)
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[peers]'
	$(BIN)/python -m benchmarks.peers --quick

# Everything a run leaves behind (the venv, demo outputs, caches, build metadata, benchmark output).
clean:
	rm -rf $(VENV) demo_route.prg demo_route.png demo_route.html .hypothesis .pytest_cache \
	    *.egg-info build benchmarks/out
	find . -path ./.git -prune -o -path ./.venv -prune -o -name __pycache__ -type d -exec rm -rf {} +
