# reisom: one-command install, tests, demo and benchmarks. Everything lives in .venv (created with python3.11).
#   make install  create/update .venv: Debian packages (as root), pinned requirements, ROS interface packages
#                 (tf2_msgs, reisom_msgs) built into the venv, editable reisom_core + reisom_nodes. Idempotent.
#   make test     install, then the whole pytest suite
#   make demo     install, then reconstruct the embedded sample bag (bags/) into out/demo/
#   make bench    install, then every `reisom bench` benchmark

PYTHON ?= python3.11
VENV   ?= .venv
VPY    := $(VENV)/bin/python

# Requirement files installed together in one pip call: core, ros, dev, then every other requirements/*.txt
# (extras such as perception.txt or export.txt). Files named *-nodeps.txt are installed afterwards with --no-deps
# (packages that would pull another torch or opencv); files named optional-*.txt are not installed here.
REQUIREMENTS_BASE   := requirements/core.txt requirements/ros.txt requirements/dev.txt
REQUIREMENTS_NODEPS := $(sort $(wildcard requirements/*-nodeps.txt))
REQUIREMENTS_EXTRAS := $(filter-out $(REQUIREMENTS_BASE) $(REQUIREMENTS_NODEPS) $(wildcard requirements/optional-*.txt),\
                         $(sort $(wildcard requirements/*.txt)))
REQUIREMENTS        := $(REQUIREMENTS_BASE) $(REQUIREMENTS_EXTRAS)

BENCHES ?= graph optimizer accuracy perception
PYTEST_ARGS ?=

# Loopback only: no DDS discovery traffic leaves this machine unless the caller widened it on purpose.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: install test demo bench clean-build

install:
	@$(PYTHON) tools/install.py --python $(PYTHON) --venv $(VENV) \
	  --requirements $(REQUIREMENTS) $(if $(REQUIREMENTS_NODEPS),--nodeps $(REQUIREMENTS_NODEPS))

test: install
	$(VPY) -m pytest -q $(PYTEST_ARGS)

demo: install
	$(VENV)/bin/reisom demo

bench: install
	@set -e; avail="$$($(VPY) -c 'from reisom_nodes.cli.discovery import command_modules as c; print(" ".join(m.NAME for m in c("reisom_nodes.cli.bench")))')"; \
	for b in $(BENCHES); do \
	  case " $$avail " in *" $$b "*) echo "== reisom bench $$b"; $(VENV)/bin/reisom bench $$b ;; \
	  *) echo "== reisom bench $$b: not available yet (skipped)";; esac; \
	done

# Forget the interface-package builds (the next `make install` rebuilds them).
clean-build:
	rm -rf $(VENV)/build $(VENV)/.reisom-stamps/interfaces-*
