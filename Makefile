# The two commands of the README, plus docs and benchmarks. Each target bootstraps .venv.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-dev

DOCS_STAMP := $(VENV)/.installed-docs

.PHONY: demo test docs bench lint pretrained pretrained-dqn clean

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e ".[dev]"
	touch $(STAMP)

$(DOCS_STAMP): $(STAMP)
	$(VENV)/bin/pip install --quiet -e ".[dev,docs]"
	touch $(DOCS_STAMP)

demo: $(STAMP)
	$(VENV)/bin/torchrl-hvac demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest -q

# The sphinx site with every tutorial executed; any warning or tutorial error fails the build.
docs: $(DOCS_STAMP)
	$(VENV)/bin/sphinx-build -W --keep-going -q -b html docs docs/_build/html

lint: $(STAMP)
	$(VENV)/bin/ruff check torchrl_hvac tests benchmarks

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/env_throughput.py
	$(VENV)/bin/python benchmarks/stack_overhead.py

# The shipped predictor/selector weights and their reports (about 16 min on 2 cores; 15 selector
# epochs, not the paper's 50): each preset's pair trains on 8 days from a mix of policies, the
# shipped DQN's among them, so run pretrained-dqn first (docs/predictor.md).
pretrained: $(STAMP)
	for preset in single_zone four_zone; do \
		$(VENV)/bin/torchrl-hvac pretrain --preset $$preset --selector-epochs 15 --policies onoff:4,random:2,dqn:2 --out torchrl_hvac/pretrained --overwrite-shipped || exit 1; \
	done

# The shipped DQN weights, the tuned recipe (torchrl_hvac.configs.TUNED_DQN with RC_DQN's frames
# and seeds; about 12 min one zone, 23 min four zones on 2 cores), one training after the other.
TUNED_FLAGS := --features tariff --airflow-levels 5 --cost-weight 3e-3 --frames 400128
pretrained-dqn: $(STAMP)
	$(VENV)/bin/torchrl-hvac train-dqn --preset single_zone $(TUNED_FLAGS) --reward-offset 2.4e-4 --seed 2 --out runs/dqn-single_zone
	cp runs/dqn-single_zone/qnet.pt torchrl_hvac/pretrained/single_zone_qnet.pt
	$(VENV)/bin/torchrl-hvac train-dqn --preset four_zone $(TUNED_FLAGS) --factored --reward-offset 4.5e-4 --seed 0 --out runs/dqn-four_zone
	cp runs/dqn-four_zone/qnet.pt torchrl_hvac/pretrained/four_zone_qnet.pt

clean:
	rm -rf $(VENV) demo-output .pytest_cache
