# Two commands do all the set-up on a fresh machine:
#   make report   — the built-in scene suite's report, out/report/index.html
#   make test     — the whole test suite
PYTHON ?= python3
VENV   := .venv
STAMP  := $(VENV)/.installed

.PHONY: report test native browser setup clean

setup: $(STAMP) native

$(STAMP): pyproject.toml
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[test]'
	@touch $@

# Native parts: a libLLVM >= 16 for Dr.Jit's LLVM backend (Debian's libllvm19).
native:
	@sh tools/setup-native.sh llvm

# A real browser for the report's tests (Debian's chromium).
browser:
	@sh tools/setup-native.sh chromium

report: setup
	$(VENV)/bin/lightgap report

test: setup browser
	$(VENV)/bin/python -m pytest

clean:
	rm -rf out .pytest_cache
