# Two commands for a fresh machine (see README):
#   make pipeline   install, then run the whole pipeline on the embedded default (dvc repro)
#   make test       install, then run the tests
VENV ?= .venv
STAMP := $(VENV)/.installed-stamp
export PATH := $(abspath $(VENV))/bin:$(PATH)

.PHONY: pipeline flow test test-all lock clean-outputs

$(STAMP): pyproject.toml constraints.txt scripts/setup.sh
	bash scripts/setup.sh $(VENV)
	touch $(STAMP)

pipeline: $(STAMP)
	dvc repro

flow: $(STAMP)
	python flows/pipeline.py

test: $(STAMP)
	bash scripts/test.sh

test-all: $(STAMP)
	bash scripts/test.sh -m ""

lock: $(STAMP)
	{ echo "# Exact versions for a bit-for-bit rebuild (pip install -c constraints.txt -e .). Regenerate: make lock"; \
	  $(VENV)/bin/pip freeze --exclude-editable | grep -viE "^(torch|tiebot)[= @]"; echo "torch==2.13.0"; } > constraints.txt
