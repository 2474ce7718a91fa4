# Cloth Retarget: every command a developer or CI needs. Needs python3 (3.11, as bpy's wheels)
# and the package registries; everything else is installed here on first use.
PYTHON ?= python3
VENV := .venv
BPY5 := $(VENV)/bpy-5.0.1
BPY42 := $(VENV)/bpy-4.2
CORE := $(VENV)/core
LINT := $(VENV)/lint
TRIMESH_WHEEL := wheels/trimesh-5.2.4-py3-none-any.whl
TRIMESH_SHA256 := 7df0c41da5733bc55b701d2ad5a22f2100733c006d6a2a83177c39264d0d1b03
TOMLI_W_WHEEL := wheels/tomli_w-1.2.0-py3-none-any.whl
TOMLI_W_SHA256 := 188306098d013b691fcadc011abd66727d3c414c571bb01b1a174ba8c983cf90

.PHONY: test test-5 test-4.2 test-core lint docs-images demo demo-full bench quality e2e extension wheels clean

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

# Does the retarget look simulated? Scenes of our own and the demo's outfit, each target against its
# re-simulation and that re-simulation's spread (bench/looks_simulated); prints its table, writes
# out/looks_simulated/. QUALITY_FLAGS picks rows and scenes: --rows geometric,dynamics --scenes NAME,...
quality: $(BPY5)/.installed
	$(BPY5)/bin/python -m bench.looks_simulated $(QUALITY_FLAGS)

test-5: $(BPY5)/.installed
	$(BPY5)/bin/python -m pytest -q
test-4.2: $(BPY42)/.installed
	$(BPY42)/bin/python -m pytest -q
test: test-5 test-4.2

# The quick loop: tests/core/, the tests that need no bpy (the core, its compiled kernels, the file
# formats, the options), in a venv without bpy, which also shows that the core never imports it.
$(CORE)/.installed: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL)
	$(PYTHON) -m venv $(CORE)
	$(CORE)/bin/pip install -q numpy==1.26.4 pytest $(NUMBA) $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL)
	touch $@
test-core: $(CORE)/.installed
	$(CORE)/bin/python -m pytest -q tests/core

# ruff, pinned: its rules are pyproject.toml's [tool.ruff.lint] (E, F, W, I; 110 columns).
RUFF := ruff==0.17.8
$(LINT)/.installed:
	$(PYTHON) -m venv $(LINT)
	$(LINT)/bin/pip install -q $(RUFF)
	touch $@
lint: $(LINT)/.installed
	$(LINT)/bin/ruff check .

# Real Blender (5.2 LTS from Debian, provisioned and cached by tests/e2e/provision_blender.sh
# unless $$BLENDER is set): validate, build, install, and drive the extension headless and in its GUI.
e2e: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL) $(NUMBA_WHEELS) $(BPY5)/.installed
	PYTHON=$(abspath $(BPY5))/bin/python $(abspath $(BPY5))/bin/python tests/e2e/run.py

# The extension's zips for Install from Disk, one per platform and Blender Python, each with that
# platform's and Python's numba wheels (cloth_retarget-VERSION-linux_x64_py311.zip ...), built and
# validated in $(DIST) by Blender's own `extension build` and `extension validate`
# (tools/build_extension.py; with the Blender make e2e provisions, or $$BLENDER); their sizes printed.
DIST ?= dist
EXTENSION_SOURCE ?= $(CURDIR)
extension: $(TRIMESH_WHEEL) $(TOMLI_W_WHEEL) $(NUMBA_WHEELS)
	mkdir -p $(DIST)
	rm -f $(DIST)/cloth_retarget-*.zip
	blender="$${BLENDER:-$$(tests/e2e/provision_blender.sh | tail -n1)}" && \
	$(PYTHON) tools/build_extension.py "$$blender" $(DIST) "$(EXTENSION_SOURCE)"

# The pictures of README.md and docs/, copied into docs/images/ from make demo's and make e2e's
# output (tools/docs_images.py); a picture whose run is not there is kept as it is.
docs-images: $(BPY5)/.installed
	$(BPY5)/bin/python tools/docs_images.py

clean:
	rm -rf $(VENV) wheels out dist
