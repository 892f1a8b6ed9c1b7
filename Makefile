# Everything a fresh machine needs is installed by these targets; nothing is assumed beforehand.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

GLTF_VALIDATOR := .tools/node_modules/gltf-validator

.PHONY: demo test characters notebooks bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m dam.demo

# The Khronos glTF validator (npm) checks the GLB writer; node ships with this machine kind.
$(GLTF_VALIDATOR):
	command -v npm >/dev/null && npm install --silent --no-save --no-fund --no-audit --prefix .tools gltf-validator@2.0.0-dev.3.10 \
	  || echo "make: could not install gltf-validator (no npm, or the registry is unreachable): its tests will be skipped" >&2

# pytest exits 5 when it collects nothing: say so, a run that tests nothing is a failure.
test: $(STAMP) $(GLTF_VALIDATOR)
	$(BIN)/python -m pytest -q; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; fi; exit $$rc

characters: $(STAMP)
	$(BIN)/crossmap characters --out meshes

# Notebooks are committed executed (outputs kept) so a viewer shows their figures.
notebooks: $(STAMP)
	$(BIN)/python notebooks/execute.py

bench: $(STAMP)
	$(BIN)/python benchmarks/evaluate_memory.py
	$(BIN)/python benchmarks/corpus_speed.py
	$(BIN)/python benchmarks/corpus_modes.py

clean:
	rm -rf $(VENV) .tools build *.egg-info
