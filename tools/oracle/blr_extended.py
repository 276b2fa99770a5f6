#!/usr/bin/env python3
"""Extended-precision oracle for Bayesian linear regression moments (`blr` fixtures).

Writes tests/fixtures/conformance/blr_extended.json in the encoding of
../shared/conformance/blr.json (README section 3: arrays {shape, data} row-major
with MATLAB shapes, weight_cov [F, F, E], derivatives in pilco's vec layouts).

Independent of propel's code: written from the model's definition in mpmath at 40
digits, with other closed forms than propel's where there is a choice:

* RBF: E[phi_i phi_j] as one Gaussian bump at the midpoint of the two centres with
  covariance L/2 (propel expands the product of two kernels as pilco's Q);
* RFF: E[phi_i phi_j] by the product-to-sum formula of the two cosines;
* V = s^-1 Cov[x, f] with s^-1 formed at 40 digits (propel never forms it);
* S = E[f f'] - M M' from the second moments (propel adds Cov[phi] terms).

Derivatives are central differences at step 1e-15 in 40-digit arithmetic
(truncation error ~1e-30); a perturbation of s moves s(a, b) and s(b, a) together and
its derivative is split equally between them (the symmetrised convention, section
4.2). Run: python3 tools/oracle/blr_extended.py (needs numpy and mpmath).
"""

import json
import os

import mpmath as mp
import numpy as np

mp.mp.dps = 40
STEP = mp.mpf("1e-15")


def feature_moments(kind, spec, m, s):
    """E[phi] (F), E[phi phi'] (F x F), Cov[x, phi] (D x F) in mpmath."""
    d = m.rows
    if kind == "linear":
        f = d + 1
        e1 = mp.matrix(f, 1)
        e2 = mp.matrix(f, f)
        cx = mp.matrix(d, f)
        for i in range(d):
            e1[i] = m[i]
            for j in range(d):
                e2[i, j] = s[i, j] + m[i] * m[j]
                cx[i, j] = s[i, j]
            e2[i, d] = m[i]
            e2[d, i] = m[i]
        e1[d] = 1
        e2[d, d] = 1
        return e1, e2, cx
    if kind == "rbf":
        c = spec["centres"]
        f = len(c)
        lam = mp.diag([mp.e ** (2 * mp.mpf(l)) for l in spec["log_lengthscales"]])
        eye = mp.eye(d)
        sl = s + lam
        sl_inv = mp.inverse(sl)
        det1 = mp.det(eye + s * mp.inverse(lam))
        e1 = mp.matrix(f, 1)
        cx = mp.matrix(d, f)
        for i in range(f):
            nu = mp.matrix([mp.mpf(v) for v in c[i]]) - m
            e1[i] = det1 ** -0.5 * mp.e ** (-0.5 * (nu.T * sl_inv * nu)[0])
            col = s * sl_inv * nu * e1[i]
            for k in range(d):
                cx[k, i] = col[k]
        half = lam / 2
        sh_inv = mp.inverse(s + half)
        det2 = mp.det(eye + 2 * s * mp.inverse(lam))
        lam_inv = mp.inverse(lam)
        e2 = mp.matrix(f, f)
        for i in range(f):
            for j in range(f):
                ci = mp.matrix([mp.mpf(v) for v in c[i]])
                cj = mp.matrix([mp.mpf(v) for v in c[j]])
                delta = ci - cj
                mid = (ci + cj) / 2 - m
                e2[i, j] = (
                    mp.e ** (-0.25 * (delta.T * lam_inv * delta)[0])
                    * det2 ** -0.5
                    * mp.e ** (-0.5 * (mid.T * sh_inv * mid)[0])
                )
        return e1, e2, cx
    if kind == "rff":
        om = [mp.matrix([mp.mpf(v) for v in row]) for row in spec["omega"]]
        ph = [mp.mpf(v) for v in spec["phase"]]
        f = len(om)
        a = mp.sqrt(mp.mpf(2) / f)

        def ecos(mu, var):
            return mp.e ** (-var / 2) * mp.cos(mu)

        mu = [(o.T * m)[0] + b for o, b in zip(om, ph)]
        e1 = mp.matrix(f, 1)
        cx = mp.matrix(d, f)
        for j in range(f):
            v = (om[j].T * s * om[j])[0]
            e1[j] = a * ecos(mu[j], v)
            col = -a * mp.e ** (-v / 2) * mp.sin(mu[j]) * (s * om[j])
            for k in range(d):
                cx[k, j] = col[k]
        e2 = mp.matrix(f, f)
        for i in range(f):
            for j in range(f):
                dm = om[i] - om[j]
                sm = om[i] + om[j]
                e2[i, j] = (a * a / 2) * (
                    ecos(mu[i] - mu[j], (dm.T * s * dm)[0])
                    + ecos(mu[i] + mu[j], (sm.T * s * sm)[0])
                )
        return e1, e2, cx
    raise ValueError(kind)


def outputs(case, m, s):
    """M (E), S (E x E), V (D x E) in mpmath."""
    inp = case["inputs"]
    kind = inp["features"]["kind"]
    w = inp["weight_mean"]  # F x E lists
    cov = inp["weight_cov"]  # F x F x E lists
    f, e = len(w), len(w[0])
    e1, e2, cx = feature_moments(kind, inp["features"], m, s)
    mu = [mp.matrix([mp.mpf(w[i][a]) for i in range(f)]) for a in range(e)]
    mm = [(mu[a].T * e1)[0] for a in range(e)]
    ss = mp.matrix(e, e)
    for a in range(e):
        for b in range(e):
            v = (mu[a].T * e2 * mu[b])[0]
            if a == b:
                v += mp.fsum(
                    mp.mpf(cov[i][j][a]) * e2[j, i] for i in range(f) for j in range(f)
                )
            ss[a, b] = v - mm[a] * mm[b]
    s_inv_cx = mp.inverse(s) * cx
    vv = mp.matrix(m.rows, e)
    for a in range(e):
        col = s_inv_cx * mu[a]
        for k in range(m.rows):
            vv[k, a] = col[k]
    return mm, ss, vv


def flat(mm, ss, vv):
    """[M; vec(S); vec(V)] column-major."""
    e, d = ss.rows, vv.rows
    out = list(mm)
    out += [ss[i, j] for j in range(e) for i in range(e)]
    out += [vv[i, j] for j in range(e) for i in range(d)]
    return out


def arr(rows):
    a = np.array(rows, dtype=float)
    if a.ndim == 1:
        a = a.reshape(-1, 1)
    return {"shape": list(a.shape), "data": a.tolist()}


def solve_case(case):
    inp = case["inputs"]
    d = len(inp["m"])
    m0 = mp.matrix([mp.mpf(v) for v in inp["m"]])
    s0 = mp.matrix([[mp.mpf(v) for v in row] for row in inp["s"]])
    mm, ss, vv = outputs(case, m0, s0)
    e = len(mm)
    n_out = e + e * e + d * e
    dm = [[mp.mpf(0)] * d for _ in range(n_out)]
    ds = [[mp.mpf(0)] * (d * d) for _ in range(n_out)]
    for k in range(d):
        up, dn = m0.copy(), m0.copy()
        up[k] += STEP
        dn[k] -= STEP
        fu, fd = flat(*outputs(case, up, s0)), flat(*outputs(case, dn, s0))
        for r in range(n_out):
            dm[r][k] = (fu[r] - fd[r]) / (2 * STEP)
    for b in range(d):
        for a in range(b, d):
            up, dn = s0.copy(), s0.copy()
            up[a, b] += STEP
            dn[a, b] -= STEP
            if a != b:
                up[b, a] += STEP
                dn[b, a] -= STEP
            fu, fd = flat(*outputs(case, m0, up)), flat(*outputs(case, m0, dn))
            for r in range(n_out):
                g = (fu[r] - fd[r]) / (2 * STEP)
                if a == b:
                    ds[r][a + d * a] = g
                else:
                    ds[r][a + d * b] = g / 2
                    ds[r][b + d * a] = g / 2
    blocks = {"M": (0, e), "S": (e, e * e), "V": (e + e * e, d * e)}
    out = {
        "M": arr([float(v) for v in mm]),
        "S": arr([[float(ss[i, j]) for j in range(e)] for i in range(e)]),
        "V": arr([[float(vv[i, j]) for j in range(e)] for i in range(d)]),
    }
    for name, (start, count) in blocks.items():
        out[f"d{name}dm"] = arr([[float(x) for x in dm[start + r]] for r in range(count)])
        out[f"d{name}ds"] = arr([[float(x) for x in ds[start + r]] for r in range(count)])
    return out


def spd(rng, n, scale):
    a = rng.uniform(-1, 1, (n, n))
    return (a @ a.T) * (scale / n) + np.eye(n) * (0.05 * scale)


def make_case(rng, cid, kind, d, e, f, ell_range, s_scale):
    m = rng.uniform(-1, 1, d)
    s = spd(rng, d, s_scale)
    if kind == "linear":
        f = d + 1
        feats = {"kind": "linear"}
    elif kind == "rbf":
        feats = {
            "kind": "rbf",
            "centres": rng.uniform(-2, 2, (f, d)).tolist(),
            "log_lengthscales": rng.uniform(*ell_range, d).tolist(),
        }
    else:
        ell = np.exp(rng.uniform(*ell_range, d))
        feats = {
            "kind": "rff",
            "omega": (rng.standard_normal((f, d)) / ell).tolist(),
            "phase": rng.uniform(0, 2 * np.pi, f).tolist(),
        }
    w = rng.uniform(-1, 1, (f, e))
    covs = np.stack([spd(rng, f, 0.05) for _ in range(e)], axis=2)
    case = {
        "id": cid,
        "dims": {"D": d, "E": e, "F": f},
        "inputs": {
            "features": feats,
            "weight_mean": w.tolist(),
            "weight_cov": covs.tolist(),
            "noise_var": rng.uniform(0.01, 0.1, e).tolist(),
            "m": m.tolist(),
            "s": s.tolist(),
        },
    }
    return case


def encode_inputs(case):
    inp = case["inputs"]
    feats = dict(inp["features"])
    for key in ("centres", "omega"):
        if key in feats:
            feats[key] = arr(feats[key])
    for key in ("log_lengthscales", "phase"):
        if key in feats:
            feats[key] = arr(feats[key])
    return {
        "features": feats,
        "weight_mean": arr(inp["weight_mean"]),
        "weight_cov": {
            "shape": list(np.array(inp["weight_cov"]).shape),
            "data": inp["weight_cov"],
        },
        "noise_var": arr(inp["noise_var"]),
        "m": arr(inp["m"]),
        "s": arr(inp["s"]),
    }


def main():
    rng = np.random.default_rng(20261216)
    specs = [
        ("blr_ext_01_linear", "linear", 3, 2, 0, (0, 0), 0.5),
        ("blr_ext_02_rbf_d6", "rbf", 6, 4, 24, (-0.3, 0.8), 0.3),
        ("blr_ext_03_rbf_narrow", "rbf", 2, 2, 15, (-1.5, -0.8), 1.5),
        ("blr_ext_04_rff_d6", "rff", 6, 4, 40, (-0.2, 0.6), 0.3),
        ("blr_ext_05_rff_wide_input", "rff", 3, 2, 25, (-0.8, -0.2), 2.0),
        ("blr_ext_06_rff_d1", "rff", 1, 1, 60, (-0.5, 0.5), 0.2),
    ]
    cases = []
    for cid, kind, d, e, f, ell, sc in specs:
        case = make_case(rng, cid, kind, d, e, f, ell, sc)
        out = solve_case(case)
        cases.append(
            {"id": cid, "dims": case["dims"], "inputs": encode_inputs(case), "outputs": out}
        )
        print(cid, "done")
    doc = {
        "schema": "propel-blr-fixture/1",
        "function": "blr",
        "description": "BLR moments and derivatives, as ../shared/conformance/blr.json; "
        "oracle: tools/oracle/blr_extended.py (mpmath, 40 digits, other closed forms, "
        "central differences at 1e-15)",
        "source": {"generator": "tools/oracle/blr_extended.py", "seed": 20261216, "set": "own"},
        "tolerance": 1e-10,
        "cases": cases,
    }
    here = os.path.dirname(os.path.abspath(__file__))
    path = os.path.join(here, "..", "..", "tests", "fixtures", "conformance", "blr_extended.json")
    with open(path, "w") as fh:
        json.dump(doc, fh, indent=1)
    print("wrote", os.path.normpath(path))


if __name__ == "__main__":
    main()
