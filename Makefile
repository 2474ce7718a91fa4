# Cloth Retarget: every command a developer or CI needs. Needs python3 (3.11, as bpy's wheels)
# and the package registries; everything else is installed here on first use.
PYTHON ?= python3
VENV := .venv
BPY5 := $(VENV)/bpy-5.0.1
BPY42 := $(VENV)/bpy-4.2
TRIMESH_WHEEL := wheels/trimesh-5.2.4-py3-none-any.whl
TRIMESH_SHA256 := 7df0c41da5733bc55b701d2ad5a22f2100733c006d6a2a83177c39264d0d1b03

.PHONY: test test-5 test-4.2 demo bench e2e extension wheels clean

# The unmodified PyPI wheel the extension bundles, checked against its known hash.
$(TRIMESH_WHEEL):
	mkdir -p wheels
	$(PYTHON) -m pip download -q --no-deps --only-binary=:all: trimesh==5.2.4 -d wheels
	echo "$(TRIMESH_SHA256)  $@" | sha256sum -c --quiet -
wheels: $(TRIMESH_WHEEL)

# Blender as a Python module, 5.0 and the 4.2 LTS, each with the bundled trimesh wheel and numba
# (the compiled kernels; the extension bundles its wheels, see NUMBA_WHEELS);
# matplotlib for the demo's pictures and Dask for the tests of runs on a cluster (tools of the demo
# and the tests only, never bundled with the extension).
TOOLS := matplotlib==3.9.2 dask==2026.8.0 distributed==2026.8.0
NUMBA := numba==0.68.1 llvmlite==0.50.0
$(BPY5)/.installed: $(TRIMESH_WHEEL)
	$(PYTHON) -m venv $(BPY5)
	$(BPY5)/bin/pip install -q bpy==5.0.1 pytest $(NUMBA) $(TOOLS) $(TRIMESH_WHEEL)
	touch $@
$(BPY42)/.installed: $(TRIMESH_WHEEL)
	$(PYTHON) -m venv $(BPY42)
	$(BPY42)/bin/pip install -q bpy==4.2.23 "numpy<2" pytest $(NUMBA) $(TOOLS) $(TRIMESH_WHEEL)
	touch $@

demo: $(BPY5)/.installed
	$(BPY5)/bin/python -m demo --compare-fitting

# Speed, side by side in one run (see bench/__main__.py); prints its table. Not part of CI.
bench: $(BPY5)/.installed
	$(BPY5)/bin/python -m bench

test-5: $(BPY5)/.installed
	$(BPY5)/bin/python -m pytest -q
test-4.2: $(BPY42)/.installed
	$(BPY42)/bin/python -m pytest -q
test: test-5 test-4.2

# Real Blender (5.2 LTS from Debian, provisioned and cached by tests/e2e/provision_blender.sh
# unless $$BLENDER is set): validate, build, install, and drive the extension headless and in its GUI.
e2e: $(TRIMESH_WHEEL) $(BPY5)/.installed
	PYTHON=$(abspath $(BPY5))/bin/python tests/e2e/run.sh

# The extension's zip for Install from Disk, built into dist/ by Blender's own `extension build`
# (with the Blender make e2e provisions, or $$BLENDER).
extension: $(TRIMESH_WHEEL)
	mkdir -p dist
	blender="$${BLENDER:-$$(tests/e2e/provision_blender.sh | tail -n1)}" && \
	"$$blender" -b --factory-startup -c extension build --source-dir "$(CURDIR)" --output-dir "$(CURDIR)/dist"

clean:
	rm -rf $(VENV) wheels out dist
