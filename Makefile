# Two commands do all the set-up on a fresh machine:
#   make demo   - install into .venv, then write the safety report of specs/pick_and_place.yaml
#   make test   - install the Debian packages the tests use (.ci/system-packages: as root or
#                 with sudo) and the .venv, then ruff, mypy and the whole test suite
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test system bench clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[all,dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/taskvet validate specs/pick_and_place.yaml
	$(BIN)/taskvet report specs/pick_and_place.yaml --out out/report

system:
	bash .ci/system-packages

test: system $(STAMP)
	$(BIN)/ruff check automaton mpc perception verify tests bench
	$(BIN)/mypy
	$(BIN)/python -m pytest -q -p no:cacheprovider

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

clean:
	rm -rf $(VENV) build *.egg-info
