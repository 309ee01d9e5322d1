# TSID, the peer of the benchmarks and of its tests (`make test` and `make bench` install it).
# Included from the top-level Makefile, which defines VENV, VPY and DEPS_STAMP.
# $(TSID_BUILD_SCRIPT) prints exactly one line on stdout, the wheel's path (its logs go to
# stderr; test/tools/test_build_tsid_wheel.py checks that contract).
#
#   make tsid             build (once, cached) libtsid from source against the venv's
#                         libpinocchio and install it with the tsid bindings into .venv
#   make tsid-wheel       only build / reuse the cached libtsid wheel
#   make tsid-check       verify the installed set (pin unchanged, pip check, RobotWrapper)
#   make tsid-clean-cache remove the cached wheel (the next `make tsid` rebuilds, ~5-25 min)
#
# Why a source build: libtsid is published as source only; pip would build it against the
# newest libpinocchio, and tsid.RobotWrapper then crashes with the venv's pin (findings.md).
TSID_VERSION       ?= 1.10.0
PTC_WHEEL_CACHE    ?= $(HOME)/.cache/ptc/wheels
TSID_BUILD_JOBS    ?= 2
TSID_STAMP         := $(VENV)/.ptc-tsid
TSID_BUILD_SCRIPT  := tools/build_tsid_wheel.sh
export PTC_WHEEL_CACHE

.PHONY: tsid tsid-wheel tsid-check tsid-clean-cache

# libpinocchio / pin versions as installed in the venv by the project's own dependencies.
TSID_PIN_VERSIONS = $(VPY) -c 'import importlib.metadata as m; print(m.version("pin"), m.version("libpinocchio"))'

define TSID_CHECK
set -e; $(VPY) -m pip check; \
$(VPY) -c 'import importlib.metadata as m, sys; \
v = {k: m.version(k) for k in ("pin", "libpinocchio", "tsid", "libtsid")}; print("tsid-check:", v); \
sys.exit(0 if v["tsid"] == v["libtsid"] == "$(TSID_VERSION)" else "tsid/libtsid version mismatch")'; \
cd /tmp && $(abspath $(VPY)) -c 'import pinocchio, tsid; u = "$(abspath urdf/youbot.urdf)"; \
r = tsid.RobotWrapper(u, [u.rsplit("/", 1)[0]], False); assert r.nv == 8, r.nv; \
print("tsid-check: tsid.RobotWrapper OK on", u, "(nv = %d)" % r.nv)'
endef

tsid: $(TSID_STAMP)

tsid-wheel: $(DEPS_STAMP)
	@set -e; set -- $$($(TSID_PIN_VERSIONS)); lib_v=$$2; \
	PYTHON=$(VPY) LIBTSID_VERSION=$(TSID_VERSION) LIBPINOCCHIO_VERSION=$$lib_v \
	    BUILD_JOBS=$(TSID_BUILD_JOBS) bash $(TSID_BUILD_SCRIPT) >/dev/null

$(TSID_STAMP): $(DEPS_STAMP) $(TSID_BUILD_SCRIPT)
	@set -e; set -- $$($(TSID_PIN_VERSIONS)); pin_v=$$1; lib_v=$$2; \
	echo "tsid: venv has pin $$pin_v, libpinocchio $$lib_v"; \
	whl=$$(PYTHON=$(VPY) LIBTSID_VERSION=$(TSID_VERSION) LIBPINOCCHIO_VERSION=$$lib_v \
	    BUILD_JOBS=$(TSID_BUILD_JOBS) bash $(TSID_BUILD_SCRIPT)); \
	test -f "$$whl" || { echo "tsid: $(TSID_BUILD_SCRIPT) printed no wheel path (got: $$whl)" >&2; exit 1; }; \
	cons=$$(mktemp); trap 'rm -f "$$cons"' EXIT; \
	printf 'pin==%s\nlibpinocchio==%s\nlibtsid==%s\ntsid==%s\n' \
	    "$$pin_v" "$$lib_v" "$(TSID_VERSION)" "$(TSID_VERSION)" > "$$cons"; \
	$(VPY) -m pip install --disable-pip-version-check -q -c "$$cons" \
	    --only-binary tsid,libtsid "$$whl" "tsid==$(TSID_VERSION)"
	@$(TSID_CHECK)
	@touch $@

tsid-check:
	@$(TSID_CHECK)

tsid-clean-cache:
	rm -rf "$(PTC_WHEEL_CACHE)"/libtsid-*
