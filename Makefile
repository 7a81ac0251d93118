# Two commands for a newcomer: `make demo` and `make test`. Each creates .venv/ when missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_BAG ?= bags/scenario_a
DEMO_OUT ?= out/demo

# Loopback-only DDS and a project-specific domain, for the demo, the tests and CI.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export ROS_DOMAIN_ID ?= 42
export AMENT_PREFIX_PATH := $(CURDIR)/$(VENV)

.PHONY: demo test lint bench venv clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet pip==26.3
	$(BIN)/pip install --quiet -r requirements.txt
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/ergorow demo --bag $(DEMO_BAG) --out $(DEMO_OUT)

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check ergorow_ros test bench tools

bench: $(STAMP)
	$(BIN)/python -m bench

clean:
	rm -rf out build *.egg-info .pytest_cache
