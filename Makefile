# Everything a fresh machine needs is installed by these targets; nothing is assumed beforehand.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# Node tools (node and npm ship with this machine kind), pinned: the Khronos glTF validator and
# playwright-core for the tests, model-viewer for the demo page's WebGL viewer.
GLTF_VALIDATOR := .tools/node_modules/gltf-validator
PLAYWRIGHT := .tools/node_modules/playwright-core
MODEL_VIEWER := .tools/node_modules/@google/model-viewer
NPM_INSTALL := npm install --silent --no-save --no-fund --no-audit --prefix .tools

.PHONY: demo test test-slow characters notebooks bench clean mediapipe

# MediaPipe's Face Mesh solution (mediapipe.solutions, which bundles its landmark model) ships up to
# 0.10.21, which pins numpy < 2: it gets a virtual environment of its own so the main one keeps its
# numpy. `crossmap track`'s worker, tools/tracker_tables.py and benchmarks/trackers.py run in it.
MEDIAPIPE_VENV := .tools/mediapipe-venv
mediapipe: $(MEDIAPIPE_VENV)/bin/python
$(MEDIAPIPE_VENV)/bin/python:
	$(PYTHON) -m venv $(MEDIAPIPE_VENV)
	$(MEDIAPIPE_VENV)/bin/python -m pip install --quiet "mediapipe==0.10.21"

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

# The whole pipeline on the virtual actor's corpus (reused from out/corpus when it matches): out/index.html.
demo: $(STAMP) $(MODEL_VIEWER)
	$(BIN)/dam demo --out out

# --no-save installs forget earlier packages in the same prefix, so all three go in one command.
$(GLTF_VALIDATOR) $(PLAYWRIGHT) $(MODEL_VIEWER) &:
	command -v npm >/dev/null && $(NPM_INSTALL) gltf-validator@2.0.0-dev.3.10 playwright-core@1.66.0 @google/model-viewer@4.4.0 \
	  || echo "make: could not install the node tools (no npm, or the registry is unreachable): their tests will be skipped" >&2

# One pytest worker per core (pytest-xdist), a test file's tests on one worker so its module
# fixtures are built once, the slowest files first (tests/conftest.py). pytest exits 5 when it
# collects nothing: say so, a run that tests nothing is a failure. `make test-slow` runs what the
# default run leaves out (notebooks that retarget or train on a corpus, long checks): about ten
# minutes more.
test: $(STAMP) $(GLTF_VALIDATOR) $(PLAYWRIGHT) $(MODEL_VIEWER)
	$(BIN)/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; fi; exit $$rc

test-slow: $(STAMP) $(GLTF_VALIDATOR) $(PLAYWRIGHT) $(MODEL_VIEWER)
	$(BIN)/python -m pytest -q -n auto --dist loadfile --no-loadscope-reorder -m slow

characters: $(STAMP)
	$(BIN)/crossmap characters --out meshes

# Notebooks are committed executed (outputs kept) so a viewer shows their figures.
notebooks: $(STAMP)
	$(BIN)/python notebooks/execute.py

# Every benchmark that prints the ratios of benchmarks/RESULTS.md (about half an hour on 2 cores);
# benchmarks/dam_select.py, the hyper-parameter search, is run by hand.
bench: $(STAMP)
	$(BIN)/python benchmarks/evaluate_memory.py
	$(BIN)/python benchmarks/corpus_speed.py
	$(BIN)/python benchmarks/corpus_modes.py
	$(BIN)/python benchmarks/bench_crossmap.py
	$(BIN)/python benchmarks/crossmap_routes.py
	$(BIN)/python benchmarks/bench_batch.py --join 8
	$(BIN)/python benchmarks/bench_aligner.py
	$(BIN)/python benchmarks/bench_align_batch.py
	$(BIN)/python benchmarks/bench_dam.py
	$(BIN)/python benchmarks/dam_compare.py
	$(BIN)/python benchmarks/bench_live.py

clean:
	rm -rf $(VENV) .tools build *.egg-info
