#!/usr/bin/env bash
# End-to-end test of the browser teacher: installs playwright-core from npm into the build tree
# (once), then browser_e2e.js drives Debian's /usr/bin/chromium headless against a real run.
# Usage: browser_e2e.sh <human_label_session program> <work dir in the build tree>
set -euo pipefail
prog=$1
work=$2
here=$(cd "$(dirname "$0")" && pwd)
for tool in node npm /usr/bin/chromium; do
  command -v "$tool" >/dev/null || { echo "browser_e2e: $tool is missing (scripts/deps.sh installs it)" >&2; exit 1; }
done
mkdir -p "$work/node"
if [ ! -f "$work/node/node_modules/playwright-core/package.json" ]; then
  [ -f "$work/node/package.json" ] || echo '{"private": true}' > "$work/node/package.json"
  (cd "$work/node" && timeout 300 npm install --no-audit --no-fund --loglevel=error playwright-core@1)
fi
rm -rf "$work/run" "$work"/chromium-profile-*
mkdir -p "$work/run"
NODE_PATH="$work/node/node_modules" timeout 240 node "$here/browser_e2e.js" "$prog" "$work/run" "$work"
