# Entry points. Every target first makes sure the toolchain is installed (the
# setup stamp), so each works on a fresh clone and is safe to run twice.
# `make help` lists the lines below that begin "#   make " (here and in mk/*.mk):
#   make demo       the firmware in simavr drives the simulated robot round the circle
#   make test       every test (native, AVR build, pytest, simavr twice); what CI runs
#   make firmware   the Uno's ELF (pio run -e uno; the default goal)
#   make setup      install what is missing (Debian packages, .venv, offline PlatformIO)
#   make test-native  the native C++ tests alone (pio test -e native)
#   make test-python  pytest host/tests alone
#   make test-firmware  the Uno build as a step of make test
#   make bench      speed and memory figures into bench/results.json, bench/stages.json
#   make clean      remove the build outputs; make distclean also the .venv and .pio-core
#   make help       this list
#
# Extension points for fragments in mk/*.mk (included below; append with +=):
#   TEST_STEPS   make targets that `make test` runs, in order, after
#                test-native, test-firmware and test-python
#   BENCH_STEPS  make targets that `make bench` runs, in order
#   DEMO_CMD     command that `make demo` runs (override with =)
#   APT_EXTRA    extra Debian packages that `make setup` installs
#   CLEAN_PATHS  paths that `make clean` removes
# Fragment targets that need the toolchain should depend on $(SETUP_STAMP);
# they may use $(PIO), $(PYTHON) and $(call header,TITLE) for a section header.
# Recipes run in bash with -eu -o pipefail.

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
.DEFAULT_GOAL := firmware

VENV   := .venv
PYTHON := $(VENV)/bin/python
# Project-local PlatformIO core: the offline stand-ins never reach ~/.platformio.
PIO    := PLATFORMIO_CORE_DIR=$(CURDIR)/.pio-core $(VENV)/bin/pio

TEST_STEPS  ?=
BENCH_STEPS ?=
DEMO_CMD    ?= $(VENV)/bin/dwt sim --trajectory circle --out out/demo.csv --plot out/demo.png
APT_EXTRA   ?=
CLEAN_PATHS ?= .pio out build

header = @printf '\n==== %s ====\n' '$(1)'

SETUP_STAMP   := $(VENV)/.setup-stamp
SETUP_INPUTS  := tools/pio-offline/setup.sh $(wildcard host/pyproject.toml) \
                 $(shell find tools/pio-offline/platforms -type f ! -name '*.pyc')
# What the stamp stands for: if any of it was deleted by hand, set up again.
SETUP_OUTPUTS := $(VENV)/bin/pio .pio-core/packages/tool-scons/scons.py \
                 .pio-core/platforms/atmelavr/platform.json .pio-core/platforms/native/platform.json

-include mk/*.mk

SETUP_FORCE := $(if $(filter-out $(wildcard $(SETUP_OUTPUTS)),$(SETUP_OUTPUTS)),FORCE)
# The stamp holds the APT_EXTRA it was made with: a fragment adding a package
# triggers setup again.
ifneq ($(strip $(APT_EXTRA)),$(strip $(file < $(SETUP_STAMP))))
SETUP_FORCE := FORCE
endif

.PHONY: setup firmware test test-native test-firmware test-python demo bench clean distclean help FORCE

help:
	@grep -h '^#   make ' Makefile mk/*.mk | sed 's/^#   //'

# ---- setup ------------------------------------------------------------------
setup: $(SETUP_STAMP)

$(SETUP_STAMP): $(SETUP_INPUTS) $(SETUP_FORCE)
	$(call header,setup)
	APT_EXTRA="$(APT_EXTRA)" bash tools/pio-offline/setup.sh
	if [ -f host/pyproject.toml ]; then \
	  $(VENV)/bin/pip install -q --disable-pip-version-check -e 'host[test]'; fi
	echo '$(strip $(APT_EXTRA))' >$@

# ---- build ------------------------------------------------------------------
firmware: $(SETUP_STAMP)
	$(call header,firmware: pio run -e uno)
	$(PIO) run -e uno

# ---- test -------------------------------------------------------------------
# Runs every step even after a failure, then fails if any step failed.
test: $(SETUP_STAMP)
	@failed=(); n=0; \
	for step in test-native test-firmware test-python $(TEST_STEPS); do \
	  n=$$((n + 1)); $(MAKE) --no-print-directory $$step || failed+=("$$step"); \
	done; \
	printf '\n==== make test: %d of %d steps passed%s ====\n' $$((n - $${#failed[@]})) $$n \
	  "$${failed:+; FAILED: $${failed[*]}}"; \
	[ $${#failed[@]} -eq 0 ]

test-native: $(SETUP_STAMP)
	$(call header,test-native: pio test -e native)
	$(PIO) test -e native

test-firmware: firmware

test-python: $(SETUP_STAMP)
	$(call header,test-python: pytest host/tests)
	@if [ -d host/tests ]; then $(PYTHON) -m pytest host/tests; \
	else echo "no host/tests yet: skipped"; fi

# ---- demo / bench -----------------------------------------------------------
demo: $(SETUP_STAMP)
	$(call header,demo)
	mkdir -p out
	$(DEMO_CMD)

bench: $(SETUP_STAMP)
	@for step in $(BENCH_STEPS); do $(MAKE) --no-print-directory $$step; done
	@$(if $(strip $(BENCH_STEPS)),,echo "BENCH_STEPS is empty: no benchmark defined yet")

# ---- clean ------------------------------------------------------------------
clean:
	rm -rf $(CLEAN_PATHS)

# Also drops the venv and the offline PlatformIO core (next target re-creates them).
distclean: clean
	rm -rf $(VENV) .pio-core

FORCE:
