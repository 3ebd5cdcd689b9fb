# Host Python package `dwt` (host/): console script, ctypes binding to lib/dwt, tests.
# The top Makefile's setup step already runs `pip install -e 'host[test]'` into $(VENV);
# these targets only make sure of it and rebuild the binding when lib/dwt changed.
#   make host        the package is importable from .venv (installs it if not)
#   make host-build  (re)build the native binding in place (python -m dwt.build)
#   make host-test   run the host tests alone
.PHONY: host host-build host-test

host: $(SETUP_STAMP)
	@$(PYTHON) -c 'import dwt.cli' 2>/dev/null || \
	  $(VENV)/bin/pip install -q --disable-pip-version-check -e 'host[test]'

host-build: host
	$(PYTHON) -m dwt.build -q

host-test: host-build
	$(PYTHON) -m pytest -q host/tests

CLEAN_PATHS += host/build
