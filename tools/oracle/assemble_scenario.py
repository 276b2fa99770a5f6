#!/usr/bin/env python3
"""assemble_scenario.py FCN INPUTS RAW OUT: the fixture of pilco-matlab's scenario
function FCN (loss_dp, loss_cdp, dynamics_dp, dynamics_cdp) from scenario_cases.py's
inputs (kept as they are) and scenario_driver.m's outputs, every output re-encoded in
the fixture encoding (Octave's jsonencode writes vectors flat and scalars bare).
Python's standard library only."""
import json
import sys


def flat(v):
    return [x for item in v for x in flat(item)] if isinstance(v, list) else [v]


def nested(v, shape):
    r, c = shape
    data = flat(v)
    assert len(data) == r * c, (len(data), shape)
    return [data[i * c:(i + 1) * c] for i in range(r)]


fcn, inputs, raw, out = sys.argv[1:5]
spec = json.load(open(inputs))
got = {c["id"]: c["outputs"] for c in json.load(open(raw))["cases"]}
for case in spec["cases"]:
    case["outputs"] = {
        name: {"shape": v["shape"], "data": nested(v["data"], v["shape"])}
        for name, v in got[case["id"]].items()
    }
what = {
    "loss_dp": ("Double-pendulum scenario cost (scenarios/doublePendulum/loss_dp.m): "
                "x = [dtheta1, dtheta2, theta1, theta2] augmented with [sin, cos] of both "
                "angles by gTrig, then lossSat with target z = [target; sin/cos of the "
                "target angles] and W = Q/width^2, Q = C'C on [sin t1, cos t1, sin t2, "
                "cos t2] with C = [p1 0 p2 0; 0 p1 0 p2] (the outer tip's distance to "
                "its target)"),
    "loss_cdp": ("Cart-double-pendulum scenario cost (scenarios/cartDoublePendulum/"
                 "loss_cdp.m): x = [x, dx, dtheta2, dtheta3, theta2, theta3] augmented "
                 "with [sin, cos] of both angles by gTrig, then lossSat with target z = "
                 "[target; sin/cos of the target angles] and W = Q/width^2, Q = C'C on "
                 "[x, sin t2, cos t2, sin t3, cos t3] with C = [1 -p1 0 -p2 0; 0 0 p1 0 "
                 "p2] (the outer tip's distance to its target)"),
    "dynamics_dp": ("The double pendulum's ODE (scenarios/doublePendulum/dynamics_dp.m): "
                    "dz = dynamics_dp(t, z, f1, f2) at state z = [dtheta1, dtheta2, "
                    "theta1, theta2] under constant torques u = [f1; f2]"),
    "dynamics_cdp": ("The cart-double-pendulum's ODE (scenarios/cartDoublePendulum/"
                     "dynamics_cdp.m): dz = dynamics_cdp(t, z, f) at state z = [x, dx, "
                     "dtheta2, dtheta3, theta2, theta3] under a constant force u = f"),
}[fcn]
call = (f"dz = {fcn}(0, z, u)" if fcn.startswith("dynamics")
        else f"[L, dLdm, dLds, S2] = {fcn}(cost, m, s)")
tail = (". Cases: tools/oracle/scenario_cases.py through pilco-matlab under GNU Octave "
        "7.3.0 (tools/oracle/scenario_driver.m)")
if not fcn.startswith("dynamics"):
    tail = (". With several widths, the result is the average over widths. expl = 0"
            + tail + "; the encoding of loss_cp.json (dLds raw, column-major vec order)")
fixture = {
    "schema": "pilco-oracle-fixture/1",
    "function": fcn,
    "call": call,
    "description": what + tail + ".",
    "cases": spec["cases"],
}
json.dump(fixture, open(out, "w"))
