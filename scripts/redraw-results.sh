#!/usr/bin/env bash
# Redraw docs/results/ (figures, the tidy CSV behind each, summary tables) from the runs
# committed in docs/results/runs/: the complete ones are copied into a scratch study
# folder beside their (regenerated, bit for bit) networks, `fenics-fibers study
# --report-only` draws the report, and benchmarks/seed_comparison.py prints the numbers
# that docs/results.md quotes. Nothing is run: only finished records are read.
#
# Usage: bash scripts/redraw-results.sh [STUDY.toml]     (make results)
# Env:   PY (default .venv/bin/python), KEEP=1 keeps the scratch folder.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
study=${1:-benchmarks/study_paper.toml}
work=$(mktemp -d)
trap '[ "${KEEP:-0}" = 1 ] && echo "scratch folder kept: $work" || rm -rf "$work"' EXIT
mkdir -p "$work/runs" "$work/networks"

complete=0
for run in docs/results/runs/*/; do
    name=$(basename "$run")
    if "$PY" -c 'import json, sys; sys.exit(json.load(open(sys.argv[1])).get("status") != "complete")' \
        "$run/meta.json" 2>/dev/null; then
        cp -r "$run" "$work/runs/$name"
        complete=$((complete + 1))
    else
        echo "left out (not complete): $name"
    fi
done
echo "complete runs: $complete"

# the networks of the grid, regenerated from the preset (the study does the same)
"$PY" - "$study" "$work/networks" <<'PY'
import subprocess, sys
from fenics_fibers.scenes.study import load_study
study, folder = load_study(sys.argv[1]), sys.argv[2]
for z, seed in sorted({(r.z, r.seed) for r in study.runs()}):
    subprocess.run([sys.executable, "-m", "fenics_fibers.cli", "network", "--preset", study.preset,
                    "--z", f"{z:g}", "--seed", str(seed), "-o", f"{folder}/z{z:g}_s{seed}.msh"],
                   check=True, stdout=subprocess.DEVNULL)
PY

MPLBACKEND=Agg "$PY" -m fenics_fibers.cli study "$study" --out "$work" --report-only
"$PY" benchmarks/seed_comparison.py "$work" | tee docs/results/seed_comparison.txt

cp "$work"/figures/*.png "$work"/figures/*.csv docs/results/
cp "$work"/summary/*.csv docs/results/
cp "$work/figures/notes.txt" docs/results/figure_notes.txt
echo "docs/results/ redrawn from $complete complete runs; now update docs/results.md by hand"
