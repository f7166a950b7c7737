"""The peer's figure for docs/BENCHMARKS.md: one step of neat-python 2.0.0's
RecurrentNetwork on the shape of `benches/network.rs` (150 inputs, 20 hidden
and 2 output neurons, each possible connection present with probability
DENSITY, sigmoid nodes), fed sparse sensor-like frames.

    python3 -m venv /tmp/neat && /tmp/neat/bin/pip install neat-python==2.0.0
    /tmp/neat/bin/python neural/benches/peer/neat_step.py 0.3
"""

import random
import sys
import timeit

from neat.activations import sigmoid_activation
from neat.nn import RecurrentNetwork

density = float(sys.argv[1]) if len(sys.argv) > 1 else 0.3
rng = random.Random(1)
inputs = [-(i + 1) for i in range(150)]
nodes = list(range(22))  # 20 hidden, then the 2 outputs
evals = []
for n in nodes:
    links = [(src, rng.uniform(-2, 2)) for src in inputs + nodes if rng.random() < density]
    evals.append((n, sigmoid_activation, sum, rng.uniform(-2, 2), 1.0, links))
net = RecurrentNetwork(inputs, nodes[-2:], evals)
frames = [[rng.random() if rng.random() < 0.2 else 0.0 for _ in inputs] for _ in range(64)]
connections = sum(len(e[5]) for e in evals)

state = {"t": 0}


def step():
    state["t"] = (state["t"] + 1) % 64
    net.activate(frames[state["t"]])


runs = [min(timeit.repeat(step, number=2000, repeat=5)) / 2000 for _ in range(3)]
runs.sort()
print(f"neat-python RecurrentNetwork, density {density}, {connections} connections: "
      f"median of 3 runs (best of 5 × 2000 steps each) {runs[1] * 1e6:.1f} µs per step")
