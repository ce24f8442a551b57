# Shared set-up for ./scripts/demo and ./scripts/test: a .venv with the package installed.
# Usage: source scripts/_env.sh EXTRAS   (e.g. "test", or "" for none: a sourced script without
# arguments would see the caller's own); re-installs only when pyproject.toml
# or the requested extras change. pip's and the compiler's output go to .venv/setup.log (shown
# when a step fails); the terminal shows only what this script says.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
EXTRAS="${1:-}"
PY="${PYTHON:-python3}"
LOG="$ROOT/.venv/setup.log"
BEGAN=$SECONDS
_failed() {
  echo "$1 failed; the last lines of $LOG:" >&2
  tail -n 25 "$LOG" >&2 || true
  exit 1
}
if [ ! -x .venv/bin/python ]; then
  echo "setting up .venv on first use (1 to 3 minutes: pip, then a numba compile; log: .venv/setup.log)" >&2
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip >>"$LOG" 2>&1 || _failed "upgrading pip"
fi
SPEC="."
[ -n "$EXTRAS" ] && SPEC=".[$EXTRAS]"
STAMP=".venv/.ilc_pin_installed"
WANT="$(sha256sum pyproject.toml | cut -c1-16) $EXTRAS"
if [ ! -f "$STAMP" ] || ! grep -qxF "$WANT" "$STAMP"; then
  echo "installing ilc_pin${EXTRAS:+ with $EXTRAS} and its dependencies (pip)..." >&2
  .venv/bin/python -m pip install -q --disable-pip-version-check -e "$SPEC" >>"$LOG" 2>&1 \
    || _failed "pip install -e '$SPEC'"
  .venv/bin/python -c "import ilc_pin" >>"$LOG" 2>&1 || _failed "importing ilc_pin"
  echo "compiling the IK kernels (numba, once per installation)..." >&2
  .venv/bin/python -c "from ilc_pin.ik import warm_up; warm_up()" >>"$LOG" 2>&1 \
    || _failed "compiling the IK kernels"
  echo "$WANT" >> "$STAMP"
  echo ".venv ready in $((SECONDS - BEGAN)) s" >&2
fi
# what the caller may tell the user: ilc-pin is in .venv/bin, not on their PATH
ILC_PIN_HINT=""
if [ "$(command -v ilc-pin || true)" != "$ROOT/.venv/bin/ilc-pin" ]; then
  ILC_PIN_HINT="ilc-pin is in .venv/bin: 'source .venv/bin/activate' puts it on your PATH (or run .venv/bin/ilc-pin)"
fi
export PATH="$ROOT/.venv/bin:$PATH"
