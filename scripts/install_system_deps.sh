#!/usr/bin/env bash
# System packages the test suite needs beyond PyPI: Mesa's software Vulkan driver, so the real
# Rerun viewer can render headless screenshots (tests/viz/test_snapshot.py). Installs with
# apt-get where it can (Debian/Ubuntu as root); elsewhere says what is missing.
set -euo pipefail
if dpkg -s mesa-vulkan-drivers >/dev/null 2>&1; then
  exit 0
fi
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = "0" ]; then
  echo "installing mesa-vulkan-drivers (software Vulkan for headless Rerun screenshots)"
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq mesa-vulkan-drivers >/dev/null
else
  echo "warning: install mesa-vulkan-drivers (or any Vulkan driver) for the headless viewer test" >&2
fi
