#!/usr/bin/env bash
# Makes every figure of docs/RESULTS.md: the ceiling, the recipes and every
# option tried, five seeds each, then the charts and the options table.
# About five hours on two cores (each of the four strong recipes is 40 minutes of it).
# Outputs go to results/ (not committed); the charts to docs/results/.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build -q --release --bin evoctf
E=target/release/evoctf
# The ceiling: KB against a motionless team, the oracle, the bound U.
cargo run -q --release -p arena --example ceiling -- --json docs/results/ceiling.json > docs/results/ceiling.md
run() { $E experiment --config "$1" --seeds "${2:-1-5}" --out "results/$(basename "$1" .toml)"; }
run experiments/paper.toml
run experiments/strong.toml
run experiments/strong-home.toml
for f in experiments/tried/*.toml; do
  case "$f" in
    *generations.toml) run "$f" 1 ;;   # the single-seed runs with more compute
    *) run "$f" ;;
  esac
done
R=results
$E report --out docs/results --paper $R/paper --strong $R/strong \
  --paper-home $R/paper-home --strong-home $R/strong-home \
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
  --option "mutation: all steps smaller=$R/mutation-small" \
  --option "mutation.pattern_rate = 0.1=$R/pattern010" \
  --option "fitness.speed_bonus = 0.2=$R/speed-bonus02" \
  --option "training.opponents = 4 as a panel=$R/panel-opponents4" \
  --option "training.final_opponents = 18=$R/final-opponents18" \
  --option "paper recipe, home, training.final_opponents = 18=$R/paper-home-final-opponents18" \
  --option "strong recipe of release 0.3=$R/strong-0.3" \
  --option "strong recipe of release 0.3, pattern mutation, final_opponents = 58=$R/strong-pattern-final58" \
  --option "paper recipe, home, one robot a side=$R/paper-home-1robot" \
  --option "paper recipe, home, 0.3–0.6 m from the goal=$R/paper-home-ring06"
