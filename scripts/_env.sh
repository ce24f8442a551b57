# Shared set-up for ./scripts/demo and ./scripts/test: a .venv with the package installed.
# Usage: source scripts/_env.sh [EXTRAS]   (e.g. "test"); re-installs only when pyproject.toml
# or the requested extras change.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
EXTRAS="${1:-}"
PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ]; then
  echo "setting up .venv (first run, about a minute)..." >&2
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip >/dev/null
fi
SPEC="."
[ -n "$EXTRAS" ] && SPEC=".[$EXTRAS]"
STAMP=".venv/.ilc_pin_installed"
WANT="$(sha256sum pyproject.toml | cut -c1-16) $EXTRAS"
if [ ! -f "$STAMP" ] || ! grep -qxF "$WANT" "$STAMP"; then
  .venv/bin/python -m pip install -q --disable-pip-version-check -e "$SPEC" 2>&1 \
    | grep -v -i -E "warning|^\s*$" >&2 || true
  .venv/bin/python -c "import ilc_pin" || { echo "installation of ilc_pin failed" >&2; exit 1; }
  echo "compiling the IK kernels (numba, once per installation)..." >&2
  .venv/bin/python -c "from ilc_pin.ik import warm_up; warm_up()" \
    || { echo "compiling the IK kernels failed" >&2; exit 1; }
  echo "$WANT" >> "$STAMP"
fi
export PATH="$ROOT/.venv/bin:$PATH"
