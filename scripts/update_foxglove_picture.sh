#!/usr/bin/env bash
# Regenerate docs/foxglove.png (the README's picture) and docs/foxglove.json (the layout's
# hash it was taken with) from a fresh `wmr run --video`, opened in Foxglove Studio 1.48 in
# headless Chromium by tests/integration/test_foxglove_studio.py. Needs what that test needs:
# node, chromium, `npm ci` in tests/js, and WMR_STUDIO_ASSETS (studio-base 1.48's assets).
set -euo pipefail
cd "$(dirname "$0")/.."
WMR_UPDATE_PICTURE=1 python -m pytest -n 0 -q \
  "tests/integration/test_foxglove_studio.py::test_foxglove_studio_shows_the_log_with_the_layout"
echo "wrote docs/foxglove.png and docs/foxglove.json"
