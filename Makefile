# Two commands from a fresh clone: `make demo`, `make test` (and `make bench`).
# The venv is created on first use; the package is installed non-editable so that its
# data files (ament index marker, URDF, config, lib/ptc_controller wrappers) land.
PYTHON ?= python3
VENV   := .venv
VPY    := $(VENV)/bin/python
PTC    := $(VENV)/bin/ptc
DEPS_STAMP := $(VENV)/.ptc-deps
PKG_STAMP  := $(VENV)/.ptc-pkg
SOURCES := setup.py package.xml $(shell find ptc_controller ptc_sim ptc_msgs_py config urdf scripts resource -type f -not -name '*.pyc' 2>/dev/null)
PYTEST_ARGS ?=
BENCH_OUT ?= bench/results

.PHONY: install demo test bench clean

# The TSID peer (benchmarks and tests): builds/caches libtsid once.
include mk/tsid.mk

$(VPY):
	$(PYTHON) -m venv $(VENV)

# Third-party dependencies, pinned in setup.py's extras; reinstalled only when setup.py changes.
$(DEPS_STAMP): setup.py | $(VPY)
	$(VPY) -m pip install --disable-pip-version-check -q '.[pypi,test]'
	touch $@

# The package itself, reinstalled whenever a source or data file changes.
# build/ is removed first: setuptools reuses build/lib, so a module moved or deleted in the
# source tree would otherwise still be packaged and installed.
$(PKG_STAMP): $(DEPS_STAMP) $(SOURCES)
	rm -rf build
	$(VPY) -m pip install --disable-pip-version-check -q --no-deps --force-reinstall .
	@# compile the numba kernels of core/fast_hierarchy.py into their on-disk cache now
	@# (~30-45 s on 2 shared cores), not in the first controller or test that loads them
	cd / && $(abspath $(VPY)) -c 'from ptc_controller.core.fast_hierarchy import warm_up; print(f"numba kernels: {warm_up():.1f} s")'
	touch $@

install: $(PKG_STAMP)

demo: install
	$(PTC) demo

# TSID (the benchmarks' peer) is part of the test set-up: its comparisons are tested too. The
# first build takes 5-10 min on 2 cores; the wheel is cached outside the repository
# (PTC_WHEEL_CACHE), so later runs install it in seconds. test/ci_guards.py: no child
# process outlives the run; with CI=true a skipped test fails it; -rs prints skip reasons.
test: install tsid
	$(VPY) -m pytest -rs test $(PYTEST_ARGS)

bench: install tsid
	$(PTC) bench paper --out $(BENCH_OUT)/paper
	$(PTC) bench perf --out $(BENCH_OUT)/perf

clean:
	rm -rf $(VENV) build *.egg-info
