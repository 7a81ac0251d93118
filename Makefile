# Two commands for a newcomer: `make demo` and `make test`. Each creates .venv/ when missing.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEMO_BAG ?= bags/scenario_a
DEMO_OUT ?= out/demo

# Loopback-only DDS and a project-specific domain, for the demo, the tests and CI: the Fast DDS
# profile binds 127.0.0.1 only, and SYSTEM_DEFAULT lets it configure discovery (LOCALHOST would
# make rmw_fastrtps add a transport on every interface). docs/node.md, "Loopback only".
export FASTRTPS_DEFAULT_PROFILES_FILE ?= $(CURDIR)/config/fastdds_localhost.xml
export FASTDDS_DEFAULT_PROFILES_FILE ?= $(FASTRTPS_DEFAULT_PROFILES_FILE)
export ROS_AUTOMATIC_DISCOVERY_RANGE = SYSTEM_DEFAULT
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
