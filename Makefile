# Every target builds .venv by itself from a fresh clone.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test lint bench testbed testbed-realistic clean sysdeps

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --disable-pip-version-check -e '.[dev,plot,sim,dask]'
	touch $(STAMP)

# System packages the namespace tests need (babeld, nftables, iproute2) and olsrd
# with its jsoninfo plugin, built from ../shared/third_party/olsrd when no olsrd is
# on PATH; only when running as root and they are missing.
sysdeps:
	@tools/install-sysdeps

demo: $(STAMP)
	$(BIN)/manetd sim configs/scenarios/corridor_ekf.yaml --out report

test: $(STAMP) sysdeps
	$(BIN)/pytest -q

lint: $(STAMP)
	$(BIN)/ruff check manetd tests tools
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python tools/bench.py

# The full corridor under each routing daemon, one after the other (each about as long
# as the mission): babeld with 0.2 s hellos, olsrd with the scenario's timers (those the
# simulator's routing model runs with); reports in report-testbed/babeld and /olsrd.
testbed: $(STAMP) sysdeps
	$(BIN)/python tools/testbed configs/scenarios/corridor.yaml --out report-testbed/babeld --daemon babeld --hello-interval 0.2
	$(BIN)/python tools/testbed configs/scenarios/corridor.yaml --out report-testbed/olsrd --daemon olsrd

# corridor_realistic (the shadowing radio per ordered pair) under babeld with the
# scenario's timers, about 25 minutes; report in report-testbed/realistic-babeld.
testbed-realistic: $(STAMP) sysdeps
	$(BIN)/python tools/testbed configs/scenarios/corridor_realistic.yaml --out report-testbed/realistic-babeld --daemon babeld

clean:
	rm -rf $(VENV) report report-testbed .pytest_cache .mypy_cache .ruff_cache
