# rigpipe — two commands from a fresh clone: `make demo` and `make test`.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test bench venv clean fuzz docs

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,docs]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python scripts/demo.py

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 tests

# atheris harnesses fuzz/fuzz_*.py, FUZZ_SECONDS each (not part of `make test`); crash inputs land in fuzz/crashes/
FUZZ_SECONDS ?= 30
fuzz: $(STAMP)
	@$(BIN)/python -c 'import atheris' 2>/dev/null || $(BIN)/python -m pip install -q 'atheris>=2.3'   # the [fuzz] extra
	@mkdir -p fuzz/crashes
	@for f in fuzz/fuzz_*.py; do echo "== $$f ($(FUZZ_SECONDS) s)"; \
	  $(BIN)/python $$f -max_total_time=$(FUZZ_SECONDS) -artifact_prefix=fuzz/crashes/ || exit 1; done

# the documentation site (docs/, mkdocs.yml) into build/site/; --strict: a broken link, anchor or
# nav entry, a page left out of the nav or a docstring that cannot be rendered fails the build
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict --site-dir build/site
	@echo "site: build/site/index.html"

bench: $(STAMP)
	$(BIN)/python bench/run.py

clean:
	rm -rf $(VENV) build *.egg-info recordings/*.rigpipe demo_out
