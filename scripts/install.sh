#!/usr/bin/env bash
# Install everything Modular Designer and its tests need on a fresh Debian/Ubuntu machine:
# Debian's chromium (for the real-browser test; never a downloaded browser) and the
# package itself with its test extras.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v chromium >/dev/null 2>&1; then
  SUDO=""
  if [ "$(id -u)" != "0" ]; then SUDO="sudo"; fi
  if command -v apt-get >/dev/null 2>&1; then
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq chromium >/dev/null
  else
    echo "note: no apt-get here; install chromium yourself for tests/test_browser.py" >&2
  fi
fi

python3 -m pip install -q -e '.[test]'
if command -v pyenv >/dev/null 2>&1; then pyenv rehash; fi  # make the 'designer' command visible
echo "installed: run 'designer serve' to start the designer, 'python3 -m pytest' to run the tests"
