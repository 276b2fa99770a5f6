#!/usr/bin/env python3
"""assemble_fixture.py INPUTS RAW OUT: the fixture from fitc_cases.py's inputs (kept
byte for byte) and gp1d_driver.m's outputs, every array re-encoded in the fixture
encoding (Octave's jsonencode writes vectors flat)."""
import json
import sys

import numpy as np

inputs, raw, out = sys.argv[1:4]
spec = json.load(open(inputs))
got = {c["id"]: c["outputs"] for c in json.load(open(raw))["cases"]}
for case in spec["cases"]:
    outs = {}
    for name, v in got[case["id"]].items():
        a = np.array(v["data"], dtype=float).reshape(v["shape"])
        outs[name] = {"shape": list(v["shape"]), "data": a.tolist()}
    case["outputs"] = outs
fixture = {
    "schema": "pilco-oracle-fixture/1",
    "function": "gp1d",
    "call": "[M, S, V, dMdm, dSdm, dVdm, dMds, dSds, dVds] = gp1d(gpmodel, m, s)",
    "description": "Cart-pole-sized FITC cases (tools/oracle/fitc_cases.py: n = 300-400, "
    "50-100 inducing inputs, D = 6, E = 4) through pilco-matlab's gp1d under Octave "
    "(tools/oracle/gp1d_driver.m); the encoding of gp1d.json.",
    "cases": spec["cases"],
}
json.dump(fixture, open(out, "w"))
