# The two commands of the README:
#   make demo   set up, then run the paper's scenario 2 with four agent processes
#   make test   set up, then lint, type-check and run every test
# The interpreter of .venv: the first of PYTHONS that is Python >= 3.11 and can make a
# venv and build the agents' compiled step (ensurepip, the C headers), else python3. The
# distribution's CPython comes first: Debian's is built with PGO and LTO, and runs the
# swarm's Python about a fifth faster than a build without them, as pyenv's is by default
# (docs/scaling.md, "Why the defaults are what they are"). `make PYTHON=...` chooses another.
PYTHONS ?= /usr/bin/python3 python3
USABLE := import ensurepip, os, sys, sysconfig; ensurepip.version(); \
  sys.exit(sys.version_info < (3, 11) or not os.path.isfile(os.path.join(sysconfig.get_paths()["include"], "Python.h")))
ifeq ($(origin PYTHON),undefined)
PYTHON := $(shell for p in $(PYTHONS); do $$p -c '$(USABLE)' 2>/dev/null && { echo $$p; exit; }; done; echo python3)
endif
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test unit system lint typecheck bench native clean

# The example law package (examples/splay-law) too: the tests fly its law; and the
# cluster extra (Dask distributed): the tests start a scheduler and workers.
# Byte-compiled once here: an editable install under PYTHONDONTWRITEBYTECODE never
# writes its .pyc, and every process would compile the modules it imports again
# (about 0.07 s of CPU per agent at start-up; 65 processes start at N = 64).
COMPILE := $(BIN)/python -m compileall -q -x '/(\.venv|tests|runs|build)/' agent common core operator record sim world lab

$(STAMP): pyproject.toml examples/splay-law/pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else "Python >= 3.11 is needed, found " + sys.version)'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,viz,cluster]'
	$(BIN)/python -m pip install --quiet -e examples/splay-law
	$(COMPILE)
	@touch $(STAMP)

# The agents' control step compiled by mypyc (agent/native.py): once per change of the
# sources (about a minute of CPU), nothing when it is built; without it (no C compiler) the
# agents run interpreted, and the tests of the build say why.
native: $(STAMP)
	@$(BIN)/python -m uavswarm.agent.native build || echo "no compiled build: the agents run their control step interpreted"

demo: native
	$(BIN)/operator up --agents 4 --scenario paper-2 --out runs/paper-2

# Real-time scale at N = 4, 16, 32, 64, radio latency, message cost, the simulators, lockstep
# (about 15-26 minutes); writes docs/performance.md and docs/performance.json.
bench: native
	$(BIN)/operator bench $(BENCH_FLAGS)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

typecheck: $(STAMP)
	@mkdir -p .typecheck && ln -sfn .. .typecheck/uavswarm
	$(BIN)/mypy -p uavswarm.core -p uavswarm.common -p uavswarm.agent -p uavswarm.world -p uavswarm.operator -p uavswarm.sim -p uavswarm.lab -p uavswarm.record -p uavswarm_px4

# pytest exits 5 when it collects nothing: that is a broken suite, not a pass.
define run_pytest
	$(BIN)/python -m pytest $(1); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests"; exit 1; fi; exit $$rc
endef

unit: native
	@$(call run_pytest,-m "not system")

system: native
	@$(call run_pytest,-m "system and not realtime" -n 2)
	@$(call run_pytest,-m "system and realtime")

# The real-time system tests one at a time, with the unit tests beside them on the CPU
# they leave idle; then the system tests on the lockstep clock on both cores
# (tests/lanes.sh says why).
test: lint typecheck native
	@tests/lanes.sh $(BIN)/python

clean:
	rm -rf $(VENV) .typecheck .mypy_cache .ruff_cache .pytest_cache .test-logs runs
