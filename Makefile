# Golem: two set-up commands (README) and a few more for developers.
#   make demo   - creates .venv, installs the pinned dependencies, runs the main job on the
#                 bundled synthetic sample take and writes the results under out/
#   make test   - creates .venv, installs the same, runs the whole test suite
# Both are idempotent: the venv is rebuilt only when pyproject.toml changes.
#   make extension - downloads the OpenCV wheels into wheels/, builds one Blender extension
#                 zip per platform with Blender's own builder into build/extension/dist/ and
#                 validates each (scripts/build_extension.py)

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.golem-installed
OUT    := out

.PHONY: demo test lint bench extension clean rig

$(STAMP): pyproject.toml
	@$(PYTHON) -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else "Golem needs Python 3.11 (Blender 4.2-5.0); found " + sys.version.split()[0] + ". Install python3.11 or run: make PYTHON=/path/to/python3.11")'
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

demo: $(STAMP)
	$(BIN)/python scripts/demo.py --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python -m bench

extension: $(STAMP)
	$(BIN)/python scripts/build_extension.py --split-platforms

clean:
	rm -rf $(OUT) build dist wheels

# Rebuild assets/hanim_rig.blend from golem_addon/body/skeleton.py (never edit it by hand).
# The rig asset is saved by the oldest Blender the extension supports (4.2: it cannot read
# the file format of 5.0), from its own bpy in .venv-rig.
RIG_VENV := .venv-rig
rig:
	test -x $(RIG_VENV)/bin/python || $(PYTHON) -m venv $(RIG_VENV)
	$(RIG_VENV)/bin/python -m pip install --quiet "bpy==4.2.0"
	$(RIG_VENV)/bin/python scripts/build_rig.py
