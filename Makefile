# Every target sets itself up: it creates .venv when missing and installs tetheropt into it.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUT     ?= out/demo
PYTEST_ARGS ?=

.PHONY: demo test test-slow test-all bench validate docs clean

$(STAMP): pyproject.toml setup.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/tetheropt demo --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q -m "not slow" $(PYTEST_ARGS)

# pytest exits 5 when no test is marked slow: that is not a failure
test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow $(PYTEST_ARGS); rc=$$?; if [ $$rc -eq 5 ]; then exit 0; else exit $$rc; fi

test-all: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

validate: $(STAMP)
	$(BIN)/tetheropt validate

bench: $(STAMP)
	$(BIN)/python benchmarks/sim_step.py
	$(BIN)/python benchmarks/gjk_query.py
	test ! -f benchmarks/plan_approach.py || $(BIN)/python benchmarks/plan_approach.py

# the documentation site (mkdocs.yml, docs/) with its API reference, into site/; warnings are errors
DOCS_STAMP := $(VENV)/.docs-installed
$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install -q -e '.[docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --site-dir site

clean:
	rm -rf $(VENV) out build site *.egg-info
