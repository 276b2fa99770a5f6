#!/usr/bin/env python3
"""Inputs of cart-pole-sized FITC cases (n = 300-400 transitions, 50-100 inducing
inputs, D = 6, E = 4) for pilco-matlab's gp1d; gp1d_driver.m adds its outputs.

  python3 tools/oracle/fitc_cases.py > /tmp/fitc_inputs.json
  (python3 tools/oracle/fitc_cases.py SEED PREFIX: other cases of the same kind)
  cd tools/oracle && octave-cli --eval "gp1d_driver('/tmp/fitc_inputs.json', '/tmp/raw.json')"
  python3 tools/oracle/assemble_fixture.py /tmp/fitc_inputs.json /tmp/raw.json \
      tests/fixtures/conformance/gp1d_large.json

(the driver finds pilco-matlab in ../shared/anchors, beside the checkout; numpy). Inputs look like
a cart-pole model's: states spread over the swing-up, the inducing inputs a random
subset of the training inputs (as SparseGp::fit starts), small noise (σ_n ≈ 0.005-0.05, and 0.0005-0.002 in the last case),
one length-scale per output long (an input the output barely depends on).
"""
import json
import sys

import numpy as np


def case(rng, ident, n, np_, pe, noise=(0.005, 0.05)):
    d, e = 6, 4
    scale = np.array([1.5, 2.0, 3.0, 0.7, 0.7, 6.0])
    x = rng.normal(size=(n, d)) * scale
    w = rng.normal(size=(d, e)) / scale[:, None]
    y = np.sin(x @ w) + 0.3 * np.cos(0.5 * x @ w[:, ::-1]) + 0.01 * rng.normal(size=(n, e))
    hyp = np.zeros((d + 2, e))
    for a in range(e):
        ell = scale * np.exp(rng.uniform(-0.7, 0.7, size=d))
        ell[rng.integers(d)] *= 20.0
        hyp[:d, a] = np.log(ell)
        hyp[d, a] = np.log(rng.uniform(0.3, 3.0))
        hyp[d + 1, a] = np.log(rng.uniform(*noise))
    sets = []
    for _ in range(pe):
        sets.append(x[rng.choice(n, size=np_, replace=False)])
    induce = np.stack(sets, axis=2) if pe > 1 else sets[0]
    m = x[rng.integers(n)] + 0.1 * rng.normal(size=d) * scale
    a = rng.normal(size=(d, d)) * 0.1 * scale[:, None]
    s = a @ a.T + 1e-3 * np.eye(d)
    enc = lambda v: {"shape": list(v.shape), "data": v.tolist()}
    return {
        "id": ident,
        "dims": {"D": d, "E": e, "n": n, "np": np_, "pE": pe},
        "inputs": {
            "gpmodel": {"hyp": enc(hyp), "inputs": enc(x), "targets": enc(y), "induce": enc(induce)},
            "m": enc(m[:, None]),
            "s": enc(s),
        },
    }


# fitc_cases.py [SEED PREFIX]: the default makes gp1d_large.json's cases.
seed = int(sys.argv[1]) if len(sys.argv) > 1 else 20261215
prefix = sys.argv[2] if len(sys.argv) > 2 else "gp1d_large"
rng = np.random.default_rng(seed)
cases = [
    case(rng, f"{prefix}_01", 300, 50, 1),
    case(rng, f"{prefix}_02", 350, 75, 4),
    case(rng, f"{prefix}_03", 400, 100, 1),
    # A nearly noise-free simulator: σ_f/σ_n up to 6000.
    case(rng, f"{prefix}_04", 300, 60, 1, noise=(0.0005, 0.002)),
]
print(json.dumps({"cases": cases}))
