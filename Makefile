PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo demo-dam-break serve test test-all bench bench-peers lint clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[service,dask,test]'
	touch $(STAMP)

demo: install
	$(BIN)/python -m service.demo --out results/demo_service

demo-dam-break: install
	$(BIN)/isph run dam_break --overwrite --out results/demo_dam_break
	$(BIN)/python -m engine.compare_front results/demo_dam_break

serve: install
	$(BIN)/isph serve

test: install
	$(BIN)/pytest -q --durations=15

test-all: install
	$(BIN)/pytest -q -m ''

bench: install
	$(BIN)/python benchmarks/accuracy_cost.py
	$(BIN)/python benchmarks/step_cost.py
	$(BIN)/python benchmarks/step_ab.py
	$(BIN)/python benchmarks/developed_step.py
	$(BIN)/python benchmarks/scaling.py
	$(BIN)/python benchmarks/washout.py
	$(BIN)/python benchmarks/service_load.py
	$(BIN)/python benchmarks/sweep_throughput.py

lint: install
	$(BIN)/ruff check engine service tests benchmarks

clean:
	rm -rf $(VENV) results .pytest_cache

bench-peers: install
	bash benchmarks/peers/setup_peers.sh
	$(BIN)/python benchmarks/peers/run_peers.py
