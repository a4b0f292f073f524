# The README's two commands: `make run` and `make test`. Both set up everything
# on a fresh machine (system library, venv, package) before they run.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PLAN ?= plans/cheezit_pivot3.yaml

.PHONY: run test setup system-deps browser lint bench clean

run: setup
	$(BIN)/regrasp run $(PLAN)

test: setup browser
	$(BIN)/python -m pytest -q

setup: system-deps $(STAMP)
	@# byte-compile the package once (some environments set PYTHONDONTWRITEBYTECODE,
	@# and every run would compile it again: about 0.1 s of start-up)
	@$(BIN)/python -m compileall -q regrasp_exec

# open3d needs libusb-1.0 at import time.
system-deps:
	@ldconfig -p | grep -q 'libusb-1.0.so.0' || { \
	  echo "installing libusb-1.0-0 (needed by open3d)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; }

# The browser tests use Debian's chromium (never a test tool's own download); the
# loopback-only checks use ss (iproute2) and the offline test unshare (util-linux).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing chromium (browser tests)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; }
	@command -v ss >/dev/null 2>&1 && command -v unshare >/dev/null 2>&1 || { \
	  echo "installing iproute2 and util-linux (network tests)"; \
	  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iproute2 util-linux; }

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,ray,franka]'
	touch $(STAMP)

lint: setup
	$(BIN)/ruff check .

bench: setup
	$(BIN)/python tools/bench_metric.py

clean:
	rm -rf out .pytest_cache
