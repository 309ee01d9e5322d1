#!/usr/bin/env bash
# Build a libtsid wheel from source against a pinned libpinocchio, once, and cache it.
#
# Why: `tsid` (the Python bindings) ships binary wheels that match libpinocchio 4.0.0, but
# `libtsid` (the C++ library) is published on PyPI as source only, and a plain
# `pip install tsid` builds it in an isolated env against the *newest* libpinocchio (4.1.x);
# tsid.RobotWrapper then crashes (MemoryError / malloc assertion). We build libtsid in a
# throw-away venv whose build requirements are pre-installed at the right versions and
# run pip with --no-build-isolation, so nothing can float.
#
# Idempotent: exits at once when the cached wheel exists.
# Output contract (mk/tsid.mk reads it): stdout is exactly one line, the wheel's path;
# everything else (pip, cmake, compiler, progress) goes to stderr.
#
# Environment:
#   PTC_WHEEL_CACHE        cache root (default: $HOME/.cache/ptc/wheels)
#   LIBTSID_VERSION        default 1.10.0
#   LIBPINOCCHIO_VERSION   default 4.0.0 (must equal the libpinocchio that `pin` pulls in)
#   CMEEL_BOOST_SPEC       default "cmeel-boost~=1.90.0" (libtsid 1.10.0's own requirement)
#   PYTHON                 interpreter for the build venv (default: python3; its X.Y must
#                          match the venv that will install the wheel)
#   BUILD_JOBS             parallel compile jobs (default 2)
#   PTC_TSID_FORCE=1       rebuild even if cached
#   PTC_TSID_BUILD_CMD     a stand-in for the build (tests): run with `bash -c` and the
#                          output directory as $1 instead of the build venv + pip wheel;
#                          it must leave libtsid-<version>-*.whl there
set -euo pipefail

# fd 3 = the real stdout, kept for the one path line; every other write goes to stderr.
exec 3>&1 1>&2

LIBTSID_VERSION=${LIBTSID_VERSION:-1.10.0}
LIBPINOCCHIO_VERSION=${LIBPINOCCHIO_VERSION:-4.0.0}
CMEEL_BOOST_SPEC=${CMEEL_BOOST_SPEC:-cmeel-boost~=1.90.0}
PYTHON=${PYTHON:-python3}
BUILD_JOBS=${BUILD_JOBS:-2}
CACHE_ROOT=${PTC_WHEEL_CACHE:-$HOME/.cache/ptc/wheels}

pyver=$("$PYTHON" -c 'import sys; print(f"cp{sys.version_info[0]}{sys.version_info[1]}")')
# One directory per (libtsid, libpinocchio, python) combination: a wheel built against
# another libpinocchio is never picked up by mistake.
CACHE_DIR="$CACHE_ROOT/libtsid-${LIBTSID_VERSION}_libpinocchio-${LIBPINOCCHIO_VERSION}_${pyver}"

find_cached() {
    compgen -G "$CACHE_DIR/libtsid-${LIBTSID_VERSION}-*.whl" | head -n 1 || true
}

cached=$(find_cached)
if [[ -n "$cached" && "${PTC_TSID_FORCE:-0}" != 1 ]]; then
    echo "build_tsid_wheel: cached: $cached" >&2
    echo "$cached" >&3
    exit 0
fi

mkdir -p "$CACHE_DIR"
work=$(mktemp -d "${TMPDIR:-/tmp}/ptc-libtsid-build.XXXXXX")
cleanup() { rm -rf "$work"; }
trap cleanup EXIT

start=$(date +%s)
echo "build_tsid_wheel: building libtsid ${LIBTSID_VERSION} against libpinocchio ${LIBPINOCCHIO_VERSION} (${pyver}, ${BUILD_JOBS} jobs, nice 19); work dir $work" >&2

build_wheel() {  # $1: output directory
    "$PYTHON" -m venv "$work/venv"
    bpy="$work/venv/bin/python"
    # Pin the build requirements ourselves. The constraint file also covers any isolated
    # build env pip might still create for a dependency.
    printf 'libpinocchio==%s\n' "$LIBPINOCCHIO_VERSION" > "$work/constraints.txt"
    export PIP_CONSTRAINT="$work/constraints.txt"
    export PIP_DISABLE_PIP_VERSION_CHECK=1
    "$bpy" -m pip install -q "cmeel[build]" "$CMEEL_BOOST_SPEC" "eiquadprog[build]" \
        "libpinocchio[build]==${LIBPINOCCHIO_VERSION}"
    got=$("$bpy" -c 'import importlib.metadata as m; print(m.version("libpinocchio"))')
    if [[ "$got" != "$LIBPINOCCHIO_VERSION" ]]; then
        echo "build_tsid_wheel: build venv has libpinocchio $got, wanted $LIBPINOCCHIO_VERSION" >&2
        exit 1
    fi

    # cmeel settings: no tests (they would double the build), our job count, and the build
    # venv's cmeel prefix on CMAKE_PREFIX_PATH so that CMake finds jrl-cmakemodules there
    # instead of trying to git-clone it (no network here but the registries).
    prefix=$("$bpy" -c 'import sysconfig, pathlib; print(pathlib.Path(sysconfig.get_paths()["platlib"]) / "cmeel.prefix")')
    export CMEEL_RUN_TESTS=OFF
    export CMEEL_JOBS="$BUILD_JOBS"
    export CMEEL_TEMP_DIR="$work/cmeel"
    export CMAKE_PREFIX_PATH="$prefix${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
    export CMAKE_BUILD_PARALLEL_LEVEL="$BUILD_JOBS"
    mkdir -p "$CMEEL_TEMP_DIR"
    # The venv's bin first: cmeel calls `cmake` from PATH (the cmake wheel pulled in by cmeel[build]).
    PATH="$work/venv/bin:$PATH" nice -n 19 "$bpy" -m pip wheel --no-deps --no-build-isolation \
        --no-binary libtsid -w "$1" "libtsid==${LIBTSID_VERSION}"
}

mkdir -p "$work/out"
if [[ -n "${PTC_TSID_BUILD_CMD:-}" ]]; then
    echo "build_tsid_wheel: stand-in build: $PTC_TSID_BUILD_CMD" >&2
    bash -c "$PTC_TSID_BUILD_CMD" build_tsid_wheel "$work/out"
else
    build_wheel "$work/out"
fi

whl=$(compgen -G "$work/out/libtsid-${LIBTSID_VERSION}-*.whl" | head -n 1 || true)
if [[ -z "$whl" ]]; then
    echo "build_tsid_wheel: no wheel produced" >&2
    exit 1
fi
rm -f "$CACHE_DIR"/libtsid-*.whl
# Copy then rename: a half-written file never looks like a cached wheel.
cp "$whl" "$CACHE_DIR/.partial"
mv "$CACHE_DIR/.partial" "$CACHE_DIR/$(basename "$whl")"
end=$(date +%s)
{
    echo "libtsid ${LIBTSID_VERSION}"
    echo "libpinocchio ${LIBPINOCCHIO_VERSION}"
    echo "python ${pyver}"
    echo "built $(date -u +%Y-%m-%dT%H:%M:%SZ) in $((end - start)) s with ${BUILD_JOBS} jobs"
} > "$CACHE_DIR/BUILD_INFO"
echo "build_tsid_wheel: built in $((end - start)) s: $CACHE_DIR/$(basename "$whl")" >&2
echo "$CACHE_DIR/$(basename "$whl")" >&3
