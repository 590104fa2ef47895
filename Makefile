# The two commands of the README: `make demo` and `make test`. Each does all set-up first.
VENV ?= .venv
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test bench
setup:
	@VENV=$(VENV) bash scripts/setup.sh

demo: setup
	$(VENV)/bin/aomitsuba demo

test: setup
	$(VENV)/bin/ruff check aomitsuba scripts tests
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict   # the docs site into site/; fails on a broken link
	$(VENV)/bin/python -m pytest -q

bench: setup
	$(VENV)/bin/aomitsuba bench
