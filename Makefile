# dynnav: `make test` and `make demo` set everything up on a fresh machine, then run.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.dynnav-installed
MUTATION_STAMP := $(VENV)/.dynnav-mutation-installed
TORCH  ?= torch==2.13.0

.PHONY: setup lint format test demo bench mutation clean

setup: $(STAMP)

$(STAMP): pyproject.toml tools/setup_system.sh
	bash tools/setup_system.sh
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first, pinned to the CPU build the machine provides (a bare `torch` pulls a CUDA build)
	$(PY) -m pip install -q $(TORCH)
	$(PY) -m pip install -q -e '.[all,test]'
	touch $(STAMP)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff check --fix .
	$(VENV)/bin/ruff format .

test: $(STAMP)
	$(PY) -m pytest -q -p no:cacheprovider

demo: $(STAMP)
	$(PY) tools/demo.py --out runs/demo

# every bench/*.py but mutation.py (hours; `make mutation`)
bench: $(STAMP)
	for b in $(filter-out bench/mutation.py,$(sort $(wildcard bench/*.py))); do echo "== $$b"; $(PY) $$b || exit 1; done

$(MUTATION_STAMP): $(STAMP)
	$(PY) -m pip install -q -e '.[mutation]'
	touch $(MUTATION_STAMP)

# mutation testing of the core modules, at low priority; hours on 2 cores for all of them. A quick
# estimate: make mutation MUTATION_ARGS='--module tasks --max-mutants 40'
mutation: $(MUTATION_STAMP)
	nice -n 19 $(PY) bench/mutation.py $(MUTATION_ARGS)

clean:
	rm -rf $(VENV) runs build *.egg-info
