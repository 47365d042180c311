# The two set-up commands of the README: `make demo` and `make test`.
# Each creates .venv/ if missing and installs the project first (scripts/setup_env.sh).
VENV  := .venv
STAMP := $(VENV)/.installed
BIN   := $(VENV)/bin
OUT   ?= outputs/quickstart

.PHONY: demo test test-all quickstart setup bench recordings clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup_env.sh scripts/ensure_system_libs.py
	bash scripts/setup_env.sh
	@touch $@

# the main job: the peel-banana dry run from the bundled recordings (nothing moves)
demo: $(STAMP)
	$(BIN)/demo2robot execute recipes/peel_banana.yaml --dry-run --log outputs/peel_banana/run.mcap

quickstart: $(STAMP)
	$(BIN)/demo2robot quickstart --out $(OUT)

# two workers (pytest-xdist), one test file each at a time: a file's tests share its stage cache.
# TEST_WORKERS=0 runs the suite in one process
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

test-all: $(STAMP)
	$(BIN)/python -m pytest -q -m "" -n $(TEST_WORKERS) --dist loadfile

recordings: $(STAMP)
	$(BIN)/python scripts/make_recordings.py

bench: $(STAMP)
	$(BIN)/python -m pip install -q --disable-pip-version-check -e ".[bench]"
	$(BIN)/python benchmarks/bench_fmap.py

clean:
	rm -rf $(VENV) outputs .pytest_cache
