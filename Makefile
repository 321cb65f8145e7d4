# lightcuts: the two commands of the README.
#   make demo   set up, then render the built-in Cornell box to demo.png (and demo.exr)
#   make test   set up, then run every test
# `make setup` installs what a fresh Debian 12 machine with only the Rust
# toolchain lacks: Intel Embree 3 (libembree-dev), and Debian's chromium and
# chromium-driver for the studio's browser tests (crates/lightcuts-studio/tests/browser.rs).

CARGO ?= cargo
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: setup demo test bench lint compare

setup:
	@if ! ldconfig -p 2>/dev/null | grep -q libembree3.so || [ ! -e /usr/include/embree3/rtcore.h ]; then \
		echo "installing libembree-dev (Intel Embree 3) ..."; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq libembree-dev; \
	fi
	@if ! command -v chromium >/dev/null 2>&1 || ! command -v chromedriver >/dev/null 2>&1; then \
		echo "installing chromium and chromium-driver (the studio's browser tests) ..."; \
		$(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq chromium chromium-driver; \
	fi

demo: setup
	$(CARGO) run --release -p lightcuts-cli -- render -o demo.png --stats demo-stats.json

test: setup
	$(CARGO) test --release --workspace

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
