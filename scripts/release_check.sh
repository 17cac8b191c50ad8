#!/usr/bin/env bash
# The release artefacts as a user gets them (issue 35, item 1), from a clean machine with Python 3.11+
# and a package index:
#   1. the tools (build, twine, check-wheel-contents) in a venv of their own, not in the test extras;
#   2. `python -m build`: the sdist from this tree, then the wheel built *from that sdist* in build's
#      fresh isolated venv (so a file the sdist lacks fails the wheel build here, not for a user);
#   3. `twine check` on both artefacts, `check-wheel-contents` on the wheel, the wheel's tag against
#      what it carries (prebuilt machine code: not py3-none-any);
#   4. the wheel installed into a fresh venv, and the README's quick start
#      (`auvsim run paper-large/fig6`) run in an empty folder, with auvsim's cache in an empty folder
#      of its own (a fresh machine: each step's time is the first run's, then a warm run's); nothing
#      may be written under the installed package by the runs.
#
#   scripts/release_check.sh [OUTDIR]    # OUTDIR: keep the sdist and the wheel there
#
# PYTHON names the interpreter (default python3); AUVSIM_PREBUILD=0 builds the pure wheel without
# prebuilt kernels instead (the build backend reads it), for the comparison of docs/performance.md. Exit 0 when every step held; the first failing
# step's output and a non-zero exit otherwise. Prints each step's time and the total.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
PY=${PYTHON:-python3}
KEEP=${1:-}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/auvsim-release.XXXXXX")
trap 'rm -rf "$WORK"' EXIT
START=$SECONDS
step_t=$SECONDS
step() {
    echo "release_check: $1 ($((SECONDS - step_t)) s)"
    step_t=$SECONDS
}

"$PY" -m venv "$WORK/tools"
"$WORK/tools/bin/python" -m pip install -q --upgrade pip
# twine 6.1: the first to read Metadata-Version 2.4 (PEP 639 license-files)
"$WORK/tools/bin/python" -m pip install -q "build>=1.2" "twine>=6.1" "check-wheel-contents>=0.6"
step "tools installed: build, twine, check-wheel-contents"

# without a folder argument `build` makes the sdist, then the wheel from the unpacked sdist
"$WORK/tools/bin/python" -m build --outdir "$WORK/dist" "$ROOT" > "$WORK/build.log" 2>&1 \
    || { tail -40 "$WORK/build.log"; echo "release_check: python -m build failed" >&2; exit 1; }
SDIST=$(ls "$WORK"/dist/*.tar.gz)
WHEEL=$(ls "$WORK"/dist/*.whl)
step "built $(basename "$SDIST") ($(du -k "$SDIST" | cut -f1) KiB) and from it $(basename "$WHEEL") ($(du -k "$WHEEL" | cut -f1) KiB)"

# the sdist holds what the README and the wheel build need
tar -tzf "$SDIST" > "$WORK/sdist.txt"
for f in _build/auvsim_build.py LICENSE CHANGELOG.md README.md MANIFEST.in scenarios/paper-large schemas docs \
         examples benchmarks tests/conftest.py; do
    grep -q "^auvsim-[^/]*/$f" "$WORK/sdist.txt" || { echo "release_check: the sdist lacks $f" >&2; exit 1; }
done
"$WORK/tools/bin/twine" check --strict "$SDIST" "$WHEEL"
"$WORK/tools/bin/check-wheel-contents" "$WHEEL"
# a wheel with prebuilt kernels carries machine code: its tag names an interpreter and a platform
if "$WORK/tools/bin/python" -c "import sys, zipfile; sys.exit(0 if any(n.endswith('.nbc') for n in zipfile.ZipFile(sys.argv[1]).namelist()) else 1)" "$WHEEL"; then
    case "$(basename "$WHEEL")" in
        *-py3-none-any.whl) echo "release_check: $WHEEL carries machine code but is tagged pure" >&2; exit 1 ;;
    esac
fi
step "twine check, check-wheel-contents and the wheel's tag hold"

"$PY" -m venv "$WORK/user"
"$WORK/user/bin/python" -m pip install -q --upgrade pip
"$WORK/user/bin/python" -m pip install -q "$WHEEL"
step "the wheel installed into a fresh venv"

mkdir "$WORK/empty"
# (from the empty folder: from here, this tree's auvsim/ would be imported instead)
PKG=$(cd "$WORK/empty" && "$WORK/user/bin/python" -c "import auvsim, os; print(os.path.dirname(auvsim.__file__))")
case "$PKG" in "$WORK"/user/*) ;; *) echo "release_check: auvsim imported from $PKG, not the fresh venv" >&2; exit 1 ;; esac
listing() { (cd "$PKG" && find . -type f ! -name '*.pyc' -printf '%p %s\n' | sort); }
listing > "$WORK/before.txt"
# as on a fresh machine: an empty user cache of its own, none of auvsim's or numba's cache settings
quick_start() {
    (cd "$WORK/empty" && env -u NUMBA_CACHE_DIR -u AUVSIM_PREBUILT_DIR -u AUVSIM_PREBUILD_INTO -u AUVSIM_NUMBA \
        AUVSIM_CACHE_DIR="$WORK/cache" "$WORK/user/bin/auvsim" run "$@" paper-large/fig6)
}
quick_start
test -s "$WORK/empty/results/fig6-ltv-sdw-50m-large.h5" \
    || { echo "release_check: the quick start wrote no results/fig6-ltv-sdw-50m-large.h5" >&2; exit 1; }
step "the README's quick start ran from an empty folder, first run"
quick_start --force -q > /dev/null
step "the quick start again, warm"
listing > "$WORK/after.txt"
diff "$WORK/before.txt" "$WORK/after.txt" \
    || { echo "release_check: the runs wrote under the installed package $PKG" >&2; exit 1; }
"$WORK/user/bin/auvsim" cache info > /dev/null
step "nothing written under $PKG; auvsim cache info"

if [ -n "$KEEP" ]; then
    mkdir -p "$KEEP" && cp "$SDIST" "$WHEEL" "$KEEP"/
fi
echo "release_check: passed in $((SECONDS - START)) s"
