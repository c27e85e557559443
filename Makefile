# reisom: one-command install, tests, demo and benchmarks. Everything lives in .venv (created with python3.11).
#   make install  create/update .venv: Debian packages (as root), the Python packages of the hash lock
#                 (requirements/lock.txt + lock-nodeps.txt, pip --require-hashes), ROS interface packages
#                 (tf2_msgs, reisom_msgs) built into the venv, editable reisom_core + reisom_nodes. Idempotent.
#   make test     install, then the whole pytest suite
#   make demo     install, then reconstruct the embedded sample bag (bags/) into out/demo/
#   make bench    install, then every `reisom bench` benchmark
#   make doctor   print the versions in use (Python, platform, key packages) and check them against the lock
#   make lock     regenerate the lock from the human-edited requirements/*.in (keeps existing pins; minutes)
#   make lock-upgrade              re-resolve everything to the newest versions the inputs allow
#   make lock UPGRADE="pkg1 pkg2"  re-resolve only these packages
#   make lock-check                the lock matches requirements/*.in (CI runs it)
# Adding a dependency: one line in the right requirements/*.in (see requirements/README.md), then `make lock`
# and `make install`; commit the .in together with requirements/lock*.txt.

PYTHON ?= python3.11
VENV   ?= .venv
VPY    := $(VENV)/bin/python
UPGRADE ?=

BENCHES ?= graph optimizer accuracy perception
PYTEST_ARGS ?=

# Loopback only: no DDS discovery traffic leaves this machine unless the caller widened it on purpose.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST

.PHONY: install test demo bench doctor lock lock-upgrade lock-check clean-build

install:
	@$(PYTHON) tools/install.py --python $(PYTHON) --venv $(VENV)

lock: install
	$(VPY) tools/lock.py $(foreach p,$(UPGRADE),--upgrade-package $(p))

lock-upgrade: install
	$(VPY) tools/lock.py --upgrade

lock-check: install
	$(VPY) tools/lock.py --check

doctor:
	@$(if $(wildcard $(VPY)),$(VPY),$(PYTHON)) tools/doctor.py --venv $(VENV)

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
