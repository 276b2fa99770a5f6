#!/usr/bin/env python3
"""gp1d (FITC moment matching with derivatives) in extended precision: numpy's
longdouble (x87 80-bit, 64-bit mantissa, eps ≈ 1.1e-19 on x86-64), an oracle written
from the formulas (pilco-matlab's gp1.m: Kmm with its 1e-6 ridge, L = chol(Kmm),
V = L⁻¹Kmn, G = sqrt(1 + (σ_f² − diag VᵀV)/σ_n²), Am = chol(σ_n² I + (V/G)(V/G)ᵀ),
β = (L Am)⁻ᵀ Am⁻¹ (V/G) (y/G), W = Kmm⁻¹ − σ_n² (L Am)⁻ᵀ (L Am)⁻¹; then the moments
over the inducing inputs as in gp0). Derivatives by central differences in
longdouble, Richardson-extrapolated over four steps (error O(h⁸) + O(noise/h)).

  python3 tools/oracle/fitc_cases.py > /tmp/fitc_large.json
  python3 tools/oracle/fitc_cases.py 7 gp1d_extended > /tmp/fitc_more.json
  python3 tools/oracle/gp1d_extended.py /tmp/fitc_large.json /tmp/fitc_more.json \
      tests/fixtures/conformance/gp1d_extended.json

(the cases of every input file, in order, into the last argument).

Outputs in the fixture encoding of gp1d.json (derivatives with respect to s already
symmetrised, Gsym of the fixture README §4.2). A test of the oracle itself: its values
agree with pilco-matlab's on gp1d_large.json to ≈ 1e-13 (double rounding there).
"""
import json
import sys

import numpy as np

LD = np.longdouble
RIDGE = LD("1e-6")
# Central-difference step, relative to the input's standard deviation. S carries
# rounding noise ≈ 1e-16 relative (βᵀQβ − tr(WQ) − M² cancel), so small steps amplify it:
# on gp1d_large_01 the dS/ds agreement with pilco-matlab is 1.3e-10 at 2e-4 and 3e-12 at
# 5e-3; with three extrapolations the truncation error at 2e-2 is below that.
STEP = LD("2e-2")


def chol(a):
    """Lower Cholesky factor, column by column, in the array's precision."""
    n = a.shape[0]
    l = np.zeros_like(a)
    for j in range(n):
        d = a[j, j] - np.dot(l[j, :j], l[j, :j])
        if d <= 0:
            raise ValueError(f"not positive definite at column {j}: {d}")
        l[j, j] = np.sqrt(d)
        l[j + 1 :, j] = (a[j + 1 :, j] - l[j + 1 :, :j] @ l[j, :j]) / l[j, j]
    return l


def solve_lower(l, b):
    """L⁻¹ b by forward substitution (b a matrix)."""
    x = np.zeros_like(b)
    for i in range(l.shape[0]):
        x[i] = (b[i] - l[i, :i] @ x[:i]) / l[i, i]
    return x


def solve_upper(u, b):
    """U⁻¹ b by back substitution."""
    n = u.shape[0]
    x = np.zeros_like(b)
    for i in range(n - 1, -1, -1):
        x[i] = (b[i] - u[i, i + 1 :] @ x[i + 1 :]) / u[i, i]
    return x


def sq_dist(a, b):
    """Squared distances between the rows of a and b."""
    return ((a[:, None, :] - b[None, :, :]) ** 2).sum(axis=2)


def posterior(hyp, x, y, z):
    """FITC's β (np) and W (np × np) for one output."""
    d = x.shape[1]
    ell = np.exp(hyp[:d])
    sf2, sn2 = np.exp(2 * hyp[d]), np.exp(2 * hyp[d + 1])
    kmm = sf2 * np.exp(-sq_dist(z / ell, z / ell) / 2) + RIDGE * np.eye(len(z), dtype=LD)
    kmn = sf2 * np.exp(-sq_dist(z / ell, x / ell) / 2)
    l = chol(kmm)
    v = solve_lower(l, kmn)
    g = np.sqrt(1 + (sf2 - (v * v).sum(axis=0)) / sn2)
    v = v / g
    am = chol(sn2 * np.eye(len(z), dtype=LD) + v @ v.T)
    at = l @ am
    eye = np.eye(len(z), dtype=LD)
    iat = solve_lower(at, eye)
    beta = iat.T @ solve_lower(am, v @ (y / g))
    kmm_inv = solve_upper(l.T, solve_lower(l, eye))
    w = kmm_inv - sn2 * (iat.T @ iat)
    return beta, w


def moments(model, m, s):
    """M (E), S (E × E), V (D × E) of gp1 at x ~ N(m, s)."""
    hyp, zs, betas, ws = model
    d, e = s.shape[0], hyp.shape[1]
    mean = np.zeros(e, dtype=LD)
    cov_in = np.zeros((d, e), dtype=LD)
    k = []
    inp = []
    for a in range(e):
        z = zs[a]
        ia = z - m
        lam = np.diag(np.exp(-hyp[:d, a]))
        scaled = ia @ lam
        b = lam @ s @ lam + np.eye(d, dtype=LD)
        tt = scaled @ solve_general(b, np.eye(d, dtype=LD))
        lq = np.exp(-(scaled * tt).sum(axis=1) / 2)
        lb = lq * betas[a]
        c = np.exp(2 * hyp[d, a]) / np.sqrt(det_general(b))
        mean[a] = lb.sum() * c
        cov_in[:, a] = (tt @ lam).T @ lb * c
        k.append(2 * hyp[d, a] - (scaled * scaled).sum(axis=1) / 2)
        inp.append(ia)
    cov = np.zeros((e, e), dtype=LD)
    for a in range(e):
        ii = inp[a] / np.exp(2 * hyp[:d, a])
        for b_ in range(a + 1):
            r = s @ np.diag(np.exp(-2 * hyp[:d, a]) + np.exp(-2 * hyp[:d, b_])) + np.eye(d, dtype=LD)
            t = 1 / np.sqrt(det_general(r))
            ij = inp[b_] / np.exp(2 * hyp[:d, b_])
            rs = solve_general(r, s) / 2
            # maha(ii, -ij, Q) = (ii + ij) Q (ii + ij)ᵀ expanded as in pilco's maha
            qa = ((ii @ rs) * ii).sum(axis=1)
            qb = ((ij @ rs) * ij).sum(axis=1)
            cross = ii @ rs @ ij.T
            big_l = np.exp(k[a][:, None] + k[b_][None, :] + qa[:, None] + qb[None, :] + 2 * cross)
            if a == b_:
                cov[a, a] = t * (betas[a] @ big_l @ betas[a] - (ws[a] * big_l).sum())
            else:
                cov[a, b_] = betas[a] @ big_l @ betas[b_] * t
                cov[b_, a] = cov[a, b_]
        cov[a, a] += np.exp(2 * hyp[d, a])
    cov -= np.outer(mean, mean)
    return mean, cov, cov_in


def refine_inverse(a, x):
    """Newton–Schulz steps X ← X(2I − AX) in longdouble from a double inverse."""
    eye = np.eye(a.shape[0], dtype=LD)
    for _ in range(3):
        x = x @ (2 * eye - a @ x)
    return x


def solve_general(a, b):
    """A⁻¹ B in longdouble (A non-symmetric, small): refined inverse times B."""
    x = np.linalg.inv(a.astype(np.float64)).astype(LD)
    return refine_inverse(a, x) @ b


def det_general(a):
    """det A (small, non-symmetric) by Gaussian elimination with partial pivoting."""
    a = a.copy()
    n = a.shape[0]
    out = LD(1)
    for j in range(n):
        p = j + int(np.argmax(np.abs(a[j:, j])))
        if p != j:
            a[[j, p]] = a[[p, j]]
            out = -out
        out *= a[j, j]
        a[j + 1 :] -= np.outer(a[j + 1 :, j] / a[j, j], a[j])
    return out


def richardson(f, x0, direction, h):
    """df/dt at t = 0 of f(x0 + t·direction): central differences at h, h/2, h/4, h/8,
    extrapolated three times (truncation O(h⁸))."""
    table = [(f(x0 + st * direction) - f(x0 - st * direction)) / (2 * st) for st in (h, h / 2, h / 4, h / 8)]
    for power in (4, 16, 64):
        table = [(power * b - a) / (power - 1) for a, b in zip(table, table[1:])]
    return table[0]


def arr(v):
    return np.array(v["data"], dtype=LD).reshape(v["shape"])


def enc(a):
    a = np.asarray(a, dtype=np.float64)
    return {"shape": list(a.shape), "data": a.tolist()}


def evaluate(case):
    g = case["inputs"]["gpmodel"]
    hyp, x, y, induce = arr(g["hyp"]), arr(g["inputs"]), arr(g["targets"]), arr(g["induce"])
    m, s = arr(case["inputs"]["m"])[:, 0], arr(case["inputs"]["s"])
    d, e = s.shape[0], hyp.shape[1]
    zs = [induce[:, :, min(a, induce.shape[2] - 1)] if induce.ndim == 3 else induce for a in range(e)]
    post = [posterior(hyp[:, a], x, y[:, a], zs[a]) for a in range(e)]
    model = (hyp, zs, [p[0] for p in post], [p[1] for p in post])

    def flat(mv, sv):
        mm, ss, vv = moments(model, mv, sv)
        # V in column-major order as the fixture's [D, E] array is compared whole.
        return np.concatenate([mm, ss.reshape(-1), vv.reshape(-1)])

    base = flat(m, s)
    nm, ns = e, e * e

    def split(v):
        return v[:nm], v[nm : nm + ns].reshape(e, e), v[nm + ns :].reshape(d, e)

    mean, cov, cov_in = split(base)
    scale_m = np.sqrt(np.diag(s))
    dm = np.zeros((len(base), d), dtype=LD)
    for i in range(d):
        step = STEP * scale_m[i]
        unit = np.zeros(d, dtype=LD)
        unit[i] = 1
        dm[:, i] = richardson(lambda mv: flat(mv, s), m, unit, step)
    ds = np.zeros((len(base), d, d), dtype=LD)
    for i in range(d):
        for j in range(i + 1):
            unit = np.zeros((d, d), dtype=LD)
            unit[i, j] = unit[j, i] = 1
            step = STEP * np.sqrt(s[i, i] * s[j, j])
            der = richardson(lambda sv: flat(m, sv), s, unit, step)
            # A symmetric perturbation moves s_ij and s_ji: each gets half.
            ds[:, i, j] = ds[:, j, i] = der if i == j else der / 2
    # Derivative layouts of gp1d: dXdm [numel(X), D], dXds [numel(X), D²] with
    # column a + D·b and X's entries in column-major order.
    def rows(block, shape):
        idx = np.arange(int(np.prod(shape))).reshape(shape).reshape(-1, order="F")
        return block[idx]

    lo = {"M": (0, nm, (e,)), "S": (nm, nm + ns, (e, e)), "V": (nm + ns, len(base), (d, e))}
    out = {"M": enc(mean[:, None]), "S": enc(cov), "V": enc(cov_in)}
    for name, (a, b, shape) in lo.items():
        # base stores X in row-major order; rows() reorders to column-major.
        block_m = rows(dm[a:b], shape)
        block_s = rows(ds[a:b], shape).reshape(b - a, d, d)
        out[f"d{name}dm"] = enc(block_m)
        out[f"d{name}ds"] = enc(block_s.transpose(0, 2, 1).reshape(b - a, d * d))
    return out


def main():
    *specs, dest = sys.argv[1:]
    cases = [c for spec in specs for c in json.load(open(spec))["cases"]]
    for c in cases:
        c["outputs"] = evaluate(c)
        c.pop("corrected", None)
        print(c["id"], file=sys.stderr)
    fixture = {
        "schema": "pilco-oracle-fixture/1",
        "function": "gp1d",
        "call": "[M, S, V, dMdm, dSdm, dVdm, dMds, dSds, dVds] = gp1d(gpmodel, m, s)",
        "description": "Cart-pole-sized FITC cases (tools/oracle/fitc_cases.py) through an "
        "extended-precision evaluation (tools/oracle/gp1d_extended.py: numpy longdouble, "
        "derivatives by Richardson-extrapolated central differences); the encoding of "
        "gp1d.json.",
        "tolerance": 1e-10,
        "cases": cases,
    }
    json.dump(fixture, open(dest, "w"))


if __name__ == "__main__":
    main()
