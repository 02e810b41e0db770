#!/usr/bin/env bash
# Idempotent set-up: Debian packages for headless MuJoCo rendering, then a virtualenv with pinned versions.
# Safe to run again: each step is skipped when already done.
set -euo pipefail
cd "$(dirname "$0")/.."

# chromium: headless, for the HTML report's browser test (tests/research/test_report.py)
APT_PACKAGES="libegl1 libopengl0 libgl1-mesa-dri libosmesa6 chromium"
missing=""
for p in $APT_PACKAGES; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
done
if [ -n "$missing" ]; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  echo "setup: installing Debian packages:$missing"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $missing >/dev/null
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv"
  "$PY" -m venv .venv
fi
stamp=.venv/.installed-$(cat requirements.lock pyproject.toml | sha1sum | cut -c1-12)
if [ ! -f "$stamp" ]; then
  echo "setup: installing Python packages (pinned in requirements.lock)"
  .venv/bin/python -m pip install -q --upgrade pip
  # opencv-contrib-python-headless replaced opencv-python-headless (same cv2 module, plus SIFT): both installed fight
  # over cv2, so remove the old one from a venv made before the swap (and the new one: they share cv2/'s files, so
  # uninstalling one breaks the other; the lock below reinstalls it)
  if .venv/bin/python -m pip show -q opencv-python-headless >/dev/null 2>&1; then
    .venv/bin/python -m pip uninstall -q -y opencv-python-headless opencv-contrib-python-headless
  fi
  .venv/bin/python -m pip install -q -r requirements.lock
  .venv/bin/python -m pip install -q --no-deps --no-build-isolation -e .
  rm -f .venv/.installed-*
  touch "$stamp"
fi
