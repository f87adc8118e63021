# Two commands for a fresh clone: `make demo` and `make test`.
# Set-up steps are file targets, so nothing expensive reruns when unchanged.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
EXT := python/shadowmap/_core.abi3.so
RUST_SRC := $(shell find rust/src -name '*.rs') Cargo.toml assets/shadow_hand_right.urdf assets/cameras/teachnet.json
OUT ?= out
export PYTHONPATH := $(CURDIR)/python

.PHONY: demo test build venv lint stubtest fmt bench clean

$(STAMP): requirements.txt
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	touch $@

venv: $(STAMP)

# Release build of the extension, in place (python/shadowmap/_core.abi3.so).
$(EXT): $(RUST_SRC) $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) $(VENV)/bin/maturin develop --release --skip-install -q
	touch $@

build: $(EXT)

# Lint first (cargo fmt, clippy -D warnings, ruff, stubtest): CI runs this target.
test: build lint stubtest
	cargo test --release -q
	$(PY) -m pytest tests

demo: build
	$(PY) -m shadowmap demo --out $(OUT)

lint: $(STAMP)
	cargo fmt --check
	cargo clippy --release --all-targets --features python -- -D warnings
	$(VENV)/bin/ruff check python tests bench studies
	$(VENV)/bin/ruff format --check python tests bench studies

# _core.pyi must describe the built extension (mypy's stubtest imports it).
stubtest: $(EXT)
	$(PY) -m mypy.stubtest shadowmap._core

fmt: $(STAMP)
	cargo fmt
	$(VENV)/bin/ruff format python tests bench studies

bench: build
	cargo bench --bench fk
	$(PY) bench/bench_fk.py

clean:
	rm -rf target $(EXT) $(OUT)
