# The two set-up commands of the README: `make demo` and `make test`.
# Each creates .venv/ if missing and installs the project first (scripts/setup_env.sh).
VENV  := .venv
STAMP := $(VENV)/.installed
BIN   := $(VENV)/bin
OUT   ?= outputs/quickstart

.PHONY: demo test setup bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup_env.sh scripts/ensure_system_libs.py
	bash scripts/setup_env.sh
	@touch $@

demo: $(STAMP)
	$(BIN)/demo2robot quickstart --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_fmap.py

clean:
	rm -rf $(VENV) outputs .pytest_cache
