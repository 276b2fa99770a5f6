#!/usr/bin/env python3
"""Inputs for pilco-matlab's double-pendulum scenarios (scenarios/doublePendulum,
scenarios/cartDoublePendulum): their costs loss_dp and loss_cdp, and their ODEs
dynamics_dp and dynamics_cdp; scenario_driver.m adds pilco-matlab's outputs,
assemble_scenario.py writes the fixture. For FCN in loss_dp, loss_cdp, dynamics_dp,
dynamics_cdp:

  python3 tools/oracle/scenario_cases.py FCN > /tmp/FCN_inputs.json
  cd tools/oracle && octave-cli --eval "scenario_driver('FCN', '/tmp/FCN_inputs.json', '/tmp/FCN_raw.json')"
  python3 tools/oracle/assemble_scenario.py FCN /tmp/FCN_inputs.json /tmp/FCN_raw.json \\
      tests/fixtures/conformance/FCN.json

(`scenario_cases.py FCN SEED PREFIX` makes other cases of the same kind). Python's
standard library only. The cost cases spread the state over a swing-up (near the
target, mid-swing, hanging, several turns), the covariances from tight (σ ≈ 0.01) to
wide (σ ≈ 1 rad, where the trig moments are far from the point values), one to
three widths, the scenario's link lengths and others, the scenario's target
(upright) and others. The ODE cases are states anywhere (angles within two turns,
velocities up to ~10 rad/s) and actions within twice the scenario's bounds.
"""
import json
import math
import random
import sys

DIMS = {"loss_dp": (4, [3, 4]), "loss_cdp": (6, [5, 6])}


def spd(rng, d, scale):
    """A A^T diag-scaled plus a small ridge: a covariance with correlations."""
    a = [[rng.gauss(0.0, 1.0) * scale[i] for _ in range(d)] for i in range(d)]
    s = [[sum(a[i][k] * a[j][k] for k in range(d)) / d for j in range(d)] for i in range(d)]
    for i in range(d):
        s[i][i] += 1e-4 * scale[i] ** 2
    return s


def enc(rows):
    return {"shape": [len(rows), len(rows[0])], "data": rows}


def case(rng, fcn, ident, spread, widths, lengths, target_kind, turn=0.0):
    """Angles `turn` (in turns of pi) from upright plus U(-1, 1) pi spread, the
    other entries N(0, spread^2), covariance entries of scale spread."""
    d, angles = DIMS[fcn]
    m = [rng.gauss(0.0, spread) for _ in range(d)]
    for a in angles:
        m[a - 1] = rng.uniform(-1.0, 1.0) * math.pi * spread + turn * math.pi
    scale = [spread * rng.uniform(0.3, 1.0) for _ in range(d)]
    target = [0.0] * d if target_kind == "upright" else [rng.uniform(-1, 1) for _ in range(d)]
    return {
        "id": ident,
        "dims": {"D": d, "nw": len(widths)},
        "inputs": {
            "cost": {
                "p": enc([lengths]),
                "width": enc([widths]),
                "expl": 0,
                "angle": enc([angles]),
                "target": enc([[t] for t in target]),
            },
            "m": enc([[v] for v in m]),
            "s": enc(spd(rng, d, scale)),
        },
    }


def ode_case(rng, fcn, ident):
    """A state and action of dynamics_dp ([dθ1, dθ2, θ1, θ2], two torques, |u| ≤ 2)
    or dynamics_cdp ([x, dx, dθ2, dθ3, θ2, θ3], one force, |u| ≤ 20)."""
    d, angles, max_u = {"dynamics_dp": (4, [3, 4], [2.0, 2.0]), "dynamics_cdp": (6, [5, 6], [20.0])}[fcn]
    z = [rng.gauss(0.0, 3.0) for _ in range(d)]
    for a in angles:
        z[a - 1] = rng.uniform(-2.0, 2.0) * math.pi
    u = [rng.uniform(-2.0, 2.0) * b for b in max_u]
    return {
        "id": ident,
        "dims": {"D": d, "U": len(u)},
        "inputs": {"z": enc([[v] for v in z]), "u": enc([[v] for v in u])},
    }


fcn = sys.argv[1]
seeds = {"loss_dp": 20261217, "loss_cdp": 20261218, "dynamics_dp": 20261219, "dynamics_cdp": 20261220}
seed = int(sys.argv[2]) if len(sys.argv) > 2 else seeds[fcn]
prefix = sys.argv[3] if len(sys.argv) > 3 else fcn
rng = random.Random(seed)
if fcn.startswith("dynamics"):
    print(json.dumps({"cases": [ode_case(rng, fcn, f"{prefix}_{k:02}") for k in range(1, 9)]}))
    sys.exit(0)
own = [0.5, 0.5] if fcn == "loss_dp" else [1.0, 1.0]
cases = [
    case(rng, fcn, f"{prefix}_01", 0.02, [0.5], own, "upright"),
    case(rng, fcn, f"{prefix}_02", 0.3, [0.5], own, "upright", turn=0.2),
    case(rng, fcn, f"{prefix}_03", 1.0, [0.5], own, "upright", turn=1.0),
    case(rng, fcn, f"{prefix}_04", 0.3, [0.25, 0.5, 1.0], own, "other", turn=0.5),
    case(rng, fcn, f"{prefix}_05", 0.5, [0.5], [rng.uniform(0.3, 1.2), rng.uniform(0.3, 1.2)], "other", turn=2.0),
    case(rng, fcn, f"{prefix}_06", 0.1, [0.75, 2.0], [0.6, 0.6], "upright", turn=-0.1),
]
print(json.dumps({"cases": cases}))
