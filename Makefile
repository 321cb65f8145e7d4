# lightcuts: the two commands of the README.
#   make demo   set up, then render the built-in Cornell box to demo.png (stats in demo-stats.json)
#   make test   set up, then run every test
# `make setup` installs what a fresh Debian 12 machine with only the Rust
# toolchain lacks: Intel Embree 3 (libembree-dev), and Debian's chromium and
# chromium-driver for the studio's browser tests (crates/lightcuts-studio/tests/browser.rs).

CARGO ?= cargo
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup demo test pytest bench lint compare

# The Python package's tests run in a virtual environment under target/.
PYTHON ?= python3
PY_VENV := target/py-venv

setup:
	@if ! ldconfig -p 2>/dev/null | grep -q libembree3.so || [ ! -e /usr/include/embree3/rtcore.h ]; then \
		echo "installing libembree-dev (Intel Embree 3) ..."; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq libembree-dev; \
	fi
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then \
		echo "installing chromium and chromium-driver (the studio's browser tests) ..."; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium chromium-driver; \
	fi
	@if ! $(PYTHON) -c "import venv, ensurepip" 2>/dev/null; then \
		echo "installing python3-venv ..."; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq python3-venv python3-dev; \
	fi

demo: setup
	$(CARGO) run --release -p lightcuts-cli -- render -o demo.png --stats demo-stats.json

test: setup
	$(CARGO) test --release --workspace
	$(MAKE) --no-print-directory pytest

# The Python package (crates/lightcuts-py): built with maturin into target/py-venv, then pytest
# (session API, and lightcuts.distributed on local Ray clusters). pytest's exit status is make's.
pytest:
	$(CARGO) build --release -p lightcuts-cli
	@[ -x $(PY_VENV)/bin/python ] || $(PYTHON) -m venv $(PY_VENV)
	$(PY_VENV)/bin/pip install -q --disable-pip-version-check "maturin>=1.5,<2" numpy pytest "ray[default]>=2.9"
	PATH="$(CURDIR)/$(PY_VENV)/bin:$$PATH" CARGO_TARGET_DIR="$(CURDIR)/target" \
		$(PY_VENV)/bin/pip install -q --disable-pip-version-check --no-build-isolation --force-reinstall --no-deps ./crates/lightcuts-py
	cd crates/lightcuts-py/tests && RAY_USAGE_STATS_ENABLED=0 LIGHTCUTS_CLI="$(CURDIR)/target/release/lightcuts" \
		"$(CURDIR)/$(PY_VENV)/bin/python" -m pytest -q -p no:cacheprovider; status=$$?; \
		if [ $$status -ne 0 ]; then echo "pytest failed (exit $$status)"; fi; exit $$status

bench: setup
	$(CARGO) run --release -p lightcuts-cli -- bench

# Render the Bitterli interiors and compare them with their path-traced references
# (slow: not part of `make test`). E.g. make compare COMPARE_ARGS="--downsample 4 -- --indirect 50000"
compare: setup
	$(CARGO) build --release -p lightcuts-cli
	scripts/compare-references $(COMPARE_ARGS)

lint:
	$(CARGO) fmt --all --check
	$(CARGO) clippy --all-targets -- -D warnings
