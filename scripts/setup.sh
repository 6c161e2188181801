#!/usr/bin/env bash
# README quick start, step 1: install what is missing, build, and run `muybridge demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
./build/muybridge demo --out out/demo
