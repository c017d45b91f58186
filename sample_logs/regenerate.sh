#!/usr/bin/env bash
# Regenerate every sample log from its scenario (bit for bit with the same library versions).
set -euo pipefail
cd "$(dirname "$0")"
for sc in scenarios/*.yaml; do
  name=$(basename "$sc" .yaml)
  tactloc simulate "$sc" -o "$name.mcap"
done
