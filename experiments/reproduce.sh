#!/usr/bin/env bash
# Makes every figure of docs/RESULTS.md: the two recipes and every option
# tried, five seeds each, then the charts and the options table. About an
# hour and a half on two cores (the strong recipe is 40 minutes of it).
# Outputs go to results/ (not committed); the charts to docs/results/.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build -q --release --bin evoctf
E=target/release/evoctf
run() { $E experiment --config "$1" --seeds "${2:-1-5}" --out "results/$(basename "$1" .toml)"; }
run experiments/paper.toml
run experiments/strong.toml
for f in experiments/tried/*.toml; do
  case "$f" in
    *generations.toml) run "$f" 1 ;;   # the single-seed runs with more compute
    *) run "$f" ;;
  esac
done
R=results
$E report --out docs/results --paper $R/paper --strong $R/strong \
  --option "training.opponents = 4=$R/opponents4" \
  --option "hall of fame: 10 champions, every 10, 2 opponents=$R/hall-of-fame" \
  --option "population = 60=$R/population60" \
  --option "training worlds: fig6 + 8 mazes=$R/mazes8" \
  --option "training worlds: fig6 + 32 mazes=$R/mazes32" \
  --option "init.density = 0=$R/init-density0" \
  --option "init.density = 0.01, init.weight_sigma = 0.1=$R/init-sparse-small" \
  --option "init.density = 0.2=$R/init-density020" \
  --option "mutation.add_connection_rate = 0.5=$R/mutation-add-connection05" \
  --option "mutation.weight_sigma = 0.2=$R/mutation-weight-sigma02" \
  --option "mutation.weight_rate = 0.3=$R/mutation-weight-rate03" \
  --option "mutation.weight_rate = 0.03=$R/mutation-weight-rate003" \
  --option "mutation.add_neuron_rate = 0.1=$R/mutation-add-neuron010" \
  --option "mutation: all steps smaller=$R/mutation-small"
