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

# The shipped predictor/selector weights and their reports (about 11 min on 2 cores; 15 selector
# epochs, not the paper's 50; the predictor then fine-tuned on its own free runs, ~1.4 min):
# each preset's pair trains on 8 days from a mix of policies, the shipped DQN's among them, so
# run pretrained-dqn first (docs/predictor.md).
pretrained: $(STAMP)
	for preset in single_zone four_zone; do \
		$(VENV)/bin/torchrl-hvac pretrain --preset $$preset --selector-epochs 15 --policies onoff:4,random:2,dqn:2 --out torchrl_hvac/pretrained --overwrite-shipped || exit 1; \
	done

# The shipped DQN weights, the tuned recipe (torchrl_hvac.configs.TUNED_DQN with RC_DQN's frames
# and seeds; about 8 min one zone, 15 min four zones on 2 cores), one training after the other.
pretrained-dqn: $(STAMP)
	for preset in single_zone four_zone; do \
		$(VENV)/bin/torchrl-hvac train-dqn --preset $$preset --recipe tuned --out runs/dqn-$$preset || exit 1; \
		cp runs/dqn-$$preset/qnet.pt torchrl_hvac/pretrained/$${preset}_qnet.pt || exit 1; \
	done

clean:
	rm -rf $(VENV) demo-output .pytest_cache
