"""Write a Laplace-only fechner library from numpy arrays with safetensors.

The values here are the exact V_gamma of a corridor: policy "near" walks to a
reward of 1 three steps away, policy "far" to a reward of 3 twelve steps away
(in arrival time a reward d steps away is worth gamma**(d-1) * r in the
ordinary convention V = sum_t gamma**t r_t). Multi-gamma value heads trained
elsewhere are written the same way: values[p, n, m] = V_{gamma_m}(state n)
under policy p.

    pip install numpy safetensors
    python examples/python/write_safetensors.py corridor.safetensors
    fechner decide corridor.safetensors 0 --discount '{"kind":"horizon","steps":8}' --k 10
"""

import json
import sys

import numpy as np
from safetensors.numpy import save_file

H = 256  # timeline range of the library (defaults.horizon)
M = 64  # discount factors, sigma = -ln(gamma) log-spaced over [1/(4H), 4]
sigma = np.exp(np.linspace(np.log(4.0), np.log(1.0 / (4 * H)), M))
gammas = np.exp(-sigma)  # increasing

states = [str(i) for i in range(13)]  # 0 is the start, 3 holds "near", 12 "far"
policies = [("near", 3, 1.0), ("far", 12, 3.0)]
values = np.zeros((len(policies), len(states), M))
actions = np.full((len(policies), len(states)), -1, dtype=np.int32)
for p, (_, goal, reward) in enumerate(policies):
    for s in range(goal):
        d = goal - s  # steps to the reward
        values[p, s] = reward * gammas ** (d - 1)
        actions[p, s] = 0  # "right"

document = {
    "format": "fechner.library/v1",
    "name": "corridor",
    "description": "two rewards on a corridor, written from numpy",
    "states": states,
    "actions": ["right"],
    "policies": [{"name": name} for name, _, _ in policies],
    "defaults": {"k": 10, "horizon": H},
}
save_file(
    {
        "gammas": gammas.astype(np.float64),
        "values": values.astype(np.float64),
        "actions": actions,
    },
    sys.argv[1] if len(sys.argv) > 1 else "corridor.safetensors",
    metadata={"fechner": json.dumps(document)},
)
