# Cloth Retarget: every command a developer or CI needs. Needs python3 (3.11, as bpy's wheels)
# and the package registries; everything else is installed here on first use.
PYTHON ?= python3
VENV := .venv
BPY5 := $(VENV)/bpy-5.0.1
BPY42 := $(VENV)/bpy-4.2
TRIMESH_WHEEL := wheels/trimesh-5.2.4-py3-none-any.whl
TRIMESH_SHA256 := 7df0c41da5733bc55b701d2ad5a22f2100733c006d6a2a83177c39264d0d1b03
TOMLI_W_WHEEL := wheels/tomli_w-1.2.0-py3-none-any.whl
TOMLI_W_SHA256 := 188306098d013b691fcadc011abd66727d3c414c571bb01b1a174ba8c983cf90

.PHONY: test test-5 test-4.2 demo demo-full bench e2e extension wheels clean

# The unmodified PyPI wheels the extension bundles for every platform, checked against their
# known hashes: trimesh, and tomli-w (job files written as TOML; Python reads them itself).
$(TRIMESH_WHEEL):
	mkdir -p wheels
	$(PYTHON) -m pip download -q --no-deps --only-binary=:all: trimesh==5.2.4 -d wheels
	echo "$(TRIMESH_SHA256)  $@" | sha256sum -c --quiet -
$(TOMLI_W_WHEEL):
	mkdir -p wheels
	$(PYTHON) -m pip download -q --no-deps --only-binary=:all: tomli-w==1.2.0 -d wheels
	echo "$(TOMLI_W_SHA256)  $@" | sha256sum -c --quiet -
# numba and llvmlite, the unmodified PyPI wheels for each platform and Python the manifest lists
# (blender_manifest.toml), checked against wheels.sha256.
NUMBA_WHEELS := wheels/.numba
NUMBA_PYTHONS := 3.11 3.13 3.14
NUMBA_PLATFORMS := manylinux_2_28_x86_64 macosx_15_0_arm64 win_amd64
$(NUMBA_WHEELS): wheels.sha256
	mkdir -p wheels
	for python in $(NUMBA_PYTHONS); do for platform in $(NUMBA_PLATFORMS); do \
		$(PYTHON) -m pip download -q --no-deps --only-binary=:all: --python-version=$$python \
			--platform=$$platform $(NUMBA) -d wheels || exit 1; done; done
	cd wheels && sha256sum -c --quiet ../wheels.sha256
	touch $@
wheels: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL) $(NUMBA_WHEELS)

# Blender as a Python module, 5.0 and the 4.2 LTS, each with the bundled trimesh wheel and numba
# (the compiled kernels; the extension bundles its wheels, see NUMBA_WHEELS);
# matplotlib for the demo's pictures and Dask for the tests of runs on a cluster (tools of the demo
# and the tests only, never bundled with the extension).
TOOLS := matplotlib==3.9.2 dask==2026.8.0 distributed==2026.8.0
NUMBA := numba==0.68.1 llvmlite==0.50.0
$(BPY5)/.installed: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL)
	$(PYTHON) -m venv $(BPY5)
	$(BPY5)/bin/pip install -q bpy==5.0.1 pytest $(NUMBA) $(TOOLS) $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL)
	touch $@
$(BPY42)/.installed: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL)
	$(PYTHON) -m venv $(BPY42)
	$(BPY42)/bin/pip install -q bpy==4.2.23 "numpy<2" pytest $(NUMBA) $(TOOLS) $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL)
	touch $@

# The demo's main job, quick: the outfit (demo/outfit.py); and everything it measures.
demo: $(BPY5)/.installed
	$(BPY5)/bin/python -m demo
demo-full: $(BPY5)/.installed
	$(BPY5)/bin/python -m demo --full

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
e2e: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL) $(NUMBA_WHEELS) $(BPY5)/.installed
	PYTHON=$(abspath $(BPY5))/bin/python $(abspath $(BPY5))/bin/python tests/e2e/run.py

# The extension's zips for Install from Disk, one per platform (each with that platform's numba
# wheels), built into dist/ by Blender's own `extension build --split-platforms` (with the Blender
# make e2e provisions, or $$BLENDER); their sizes printed.
extension: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL) $(NUMBA_WHEELS)
	mkdir -p dist
	blender="$${BLENDER:-$$(tests/e2e/provision_blender.sh | tail -n1)}" && \
	"$$blender" -b --factory-startup -c extension build --split-platforms --source-dir "$(CURDIR)" \
		--output-dir "$(CURDIR)/dist"
	for zip in dist/*.zip; do echo "$$zip: $$(( $$(stat -c %s "$$zip") / 1048576 )) MiB"; done

clean:
	rm -rf $(VENV) wheels out dist
