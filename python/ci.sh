#!/usr/bin/env bash
# CI of the Python package, as a user gets it: build the wheel and the sdist in a fresh
# virtual environment, install the wheel (with the gymnasium extra) into a second fresh
# one, type-check the installed package with mypy --strict, and run the tests against the
# real fechner binary.
#
#   python/ci.sh                              # the binary: $FECHNER_BIN or target/debug/fechner
#   FECHNER_BIN=target/release/fechner python/ci.sh
#   PYTHON=python3.12 python/ci.sh            # another interpreter (3.10 or later)
set -euo pipefail
start=$SECONDS
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
python="${PYTHON:-python3}"
bin="${FECHNER_BIN:-$root/target/debug/fechner}"
case "$bin" in /*) ;; *) bin="$PWD/$bin" ;; esac

if [ ! -x "$bin" ]; then
  echo "python/ci.sh: no fechner binary at $bin (cargo build, or set FECHNER_BIN)" >&2
  exit 1
fi
"$python" -c 'import sys; sys.exit(sys.version_info < (3, 10))' || {
  echo "python/ci.sh: $python is older than 3.10" >&2
  exit 1
}

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
pip_quiet=(--quiet --disable-pip-version-check)

echo "== build the wheel and the sdist (fresh venv)"
"$python" -m venv "$work/build-venv"
"$work/build-venv/bin/pip" install "${pip_quiet[@]}" build
# Builds the sdist, then the wheel from the unpacked sdist: both are checked.
"$work/build-venv/bin/python" -m build --outdir "$work/dist" "$here" >"$work/build.log" 2>&1 || {
  cat "$work/build.log" >&2
  exit 1
}
wheel="$(ls "$work"/dist/fechner-*.whl)"
sdist="$(ls "$work"/dist/fechner-*.tar.gz)"
echo "built $(basename "$wheel") and $(basename "$sdist")"
tar -tzf "$sdist" >"$work/sdist.txt"
if ! grep -q '/tests/test_client.py$' "$work/sdist.txt"; then
  echo "python/ci.sh: the sdist lacks the tests" >&2
  exit 1
fi

echo "== the wheel without extras: httpx and numpy only"
"$work/build-venv/bin/pip" install "${pip_quiet[@]}" "$wheel"
(cd "$work" && "$work/build-venv/bin/python" -c '
import sys, fechner
assert "gymnasium" not in sys.modules, "import fechner pulled in gymnasium"
try:
    import fechner.gym
except ImportError as e:
    assert "fechner[gymnasium]" in str(e), e
else:
    raise AssertionError("fechner.gym imported without gymnasium installed")
print("import fechner", fechner.__version__, "without gymnasium: ok")
')

echo "== install the wheel with the gymnasium extra (second fresh venv)"
"$python" -m venv "$work/venv"
py="$work/venv/bin/python"
"$work/venv/bin/pip" install "${pip_quiet[@]}" "${wheel}[gymnasium]" pytest mypy
installed="$(cd "$work" && "$py" -c 'import fechner, os; print(os.path.dirname(fechner.__file__))')"
case "$installed" in
  "$work/venv/"*) echo "fechner $("$py" -c 'import fechner; print(fechner.__version__)') at $installed" ;;
  *) echo "python/ci.sh: fechner imported from $installed, not from the venv" >&2; exit 1 ;;
esac

echo "== mypy --strict on the installed package, and on the tests that use it as a user would"
(cd "$work" && "$work/venv/bin/mypy" --strict --cache-dir "$work/mypy-cache" -p fechner)
(cd "$work" && "$work/venv/bin/mypy" --strict --cache-dir "$work/mypy-cache" "$here/tests")

echo "== pytest against $bin"
# From outside the source tree, so that only the installed package can be imported.
(cd "$work" && FECHNER_BIN="$bin" "$py" -m pytest -p no:cacheprovider -rs -q "$here/tests")

echo "python/ci.sh: passed in $((SECONDS - start)) s"
