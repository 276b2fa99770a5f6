//! Conformance against pilco-matlab: every case of every `*.json` fixture in a
//! directory (the copied fixtures by default, or `PROPEL_CONFORMANCE_DIR`) is computed
//! with propel and compared output by output at the tolerances the fixture README
//! recommends (§7). Unknown functions, unloadable cases and outputs that are not
//! computed are failures, never skips. With `PROPEL_CONFORMANCE_OUT=DIR` every
//! computed output is also written to `DIR/<file>.json` in the fixture's encoding.
//! `propagated` and `value` are built as graphs in the graph language.

use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::costs::{QuadraticCost, SaturatingCost, TrigSaturatingCost};
use propel::derivatives::{MomentJacobian, moment_jacobian};
use propel::env::{CartDoublePendulum, DoublePendulum, Dynamics};
use propel::fixtures::{Fixture, decode_array, decode_matrix, encode_matrix};
use propel::graph::{PilcoLayout, Plan, Strategy, pilco_graph};
use propel::models::{Blr, Features, Gp, GpMean, MomentWorkspace, SparseGp};
use propel::node::{ExactMoments, Node};
use propel::policies::{LinearPolicy, RbfPolicy, Squashed};
use propel::transforms::{Sin, SinSat, Trig};
use serde_json::{Map, Value, json};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

type Outputs = BTreeMap<String, DMatrix<f64>>;
type Res<T> = std::result::Result<T, String>;

// ---------------------------------------------------------------- loading

fn field<'a>(v: &'a Value, path: &str) -> Res<&'a Value> {
    let mut cur = v;
    for key in path.split('.') {
        cur = cur
            .get(key)
            .ok_or_else(|| format!("missing field {path}"))?;
    }
    Ok(cur)
}

fn array(v: &Value) -> Res<(Vec<usize>, Vec<f64>)> {
    decode_array(v).map_err(err)
}

fn matrix(v: &Value) -> Res<DMatrix<f64>> {
    decode_matrix(v).map_err(err)
}

fn mat(case: &Value, path: &str) -> Res<DMatrix<f64>> {
    matrix(field(case, path)?)
}

fn vector(case: &Value, path: &str) -> Res<DVector<f64>> {
    let m = mat(case, path)?;
    Ok(DVector::from_column_slice(m.as_slice()))
}

fn number(case: &Value, path: &str) -> Res<f64> {
    field(case, path)?
        .as_f64()
        .ok_or_else(|| format!("{path} is not a number"))
}

/// 1-based MATLAB indices → 0-based.
fn indices(case: &Value, path: &str) -> Res<Vec<usize>> {
    mat(case, path)?
        .iter()
        .map(|&x| {
            if x >= 1.0 && x.fract() == 0.0 {
                Ok(x as usize - 1)
            } else {
                Err(format!("{path}: {x} is not a 1-based index"))
            }
        })
        .collect()
}

/// Inducing inputs: `[np, D]` shared or `[np, D, E]` per output.
fn inducing(v: &Value) -> Res<Vec<DMatrix<f64>>> {
    let (s, d) = array(v)?;
    match s.len() {
        2 => Ok(vec![DMatrix::from_row_slice(s[0], s[1], &d)]),
        3 => Ok((0..s[2])
            .map(|k| DMatrix::from_fn(s[0], s[1], |i, j| d[(i * s[1] + j) * s[2] + k]))
            .collect()),
        _ => Err(format!("inducing inputs of shape {s:?}")),
    }
}

fn gaussian(case: &Value, m: &str, s: &str) -> Res<Gaussian> {
    Gaussian::new(vector(case, m)?, mat(case, s)?).map_err(|e| e.to_string())
}

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

// ---------------------------------------------------------------- layouts

fn row_block(j: &MomentJacobian, block: &DMatrix<f64>, part: usize) -> DMatrix<f64> {
    match part {
        0 => j.mean_rows(block).into_owned(),
        1 => j.cov_rows(block).into_owned(),
        _ => j.io_rows(block).into_owned(),
    }
}

/// The nine outputs `[M, S, V] × [-, dm, ds]` under the given names.
fn moment_outputs(j: &MomentJacobian, names: [&str; 3], wrt: [&str; 2]) -> Outputs {
    let mut o = Outputs::new();
    let m = &j.moments;
    o.insert(
        names[0].into(),
        DMatrix::from_column_slice(m.mean.len(), 1, m.mean.as_slice()),
    );
    o.insert(names[1].into(), m.cov.clone());
    o.insert(names[2].into(), m.io.clone());
    for (part, name) in names.iter().enumerate() {
        o.insert(format!("d{name}d{}", wrt[0]), row_block(j, &j.dm, part));
        o.insert(format!("d{name}d{}", wrt[1]), row_block(j, &j.ds, part));
    }
    o
}

fn moments_only(j: &MomentJacobian, names: [&str; 3]) -> Outputs {
    let mut o = moment_outputs(j, names, ["m", "s"]);
    o.retain(|k, _| names.contains(&k.as_str()));
    o
}

fn param_outputs(
    o: &mut Outputs,
    j: &MomentJacobian,
    names: [&str; 3],
    cols: (usize, usize),
    suffix: &str,
) {
    for (part, name) in names.iter().enumerate() {
        let b = row_block(j, &j.dp, part);
        o.insert(
            format!("d{name}d{suffix}"),
            b.columns(cols.0, cols.1).into_owned(),
        );
    }
}

// ---------------------------------------------------------------- functions

fn run_gp(case: &Value, derivs: bool, sparse: bool) -> Res<Outputs> {
    let inputs = mat(case, "inputs.gpmodel.inputs")?;
    let targets = mat(case, "inputs.gpmodel.targets")?;
    let hyp = mat(case, "inputs.gpmodel.hyp")?;
    let g = gaussian(case, "inputs.m", "inputs.s")?;
    // The hand-derived fast path; a property test checks it against the duals.
    let mut ws = MomentWorkspace::new();
    let j = if sparse {
        let z = inducing(field(case, "inputs.gpmodel.induce")?)?;
        let gp = SparseGp::new(inputs, targets, hyp, z).map_err(err)?;
        gp.moment_jacobian(&g, &mut ws).map_err(err)?
    } else {
        let gp = Gp::new(inputs, targets, hyp).map_err(err)?;
        gp.moment_jacobian(&g, &mut ws).map_err(err)?
    };
    Ok(if derivs {
        moment_outputs(&j, ["M", "S", "V"], ["m", "s"])
    } else {
        moments_only(&j, ["M", "S", "V"])
    })
}

fn run_gp2(case: &Value, derivs: bool) -> Res<Outputs> {
    let inputs = mat(case, "inputs.gpmodel.inputs")?;
    let targets = mat(case, "inputs.gpmodel.targets")?;
    let hyp = mat(case, "inputs.gpmodel.hyp")?;
    let g = gaussian(case, "inputs.m", "inputs.s")?;
    let (n, d) = inputs.shape();
    let e = targets.ncols();
    let gp = GpMean::new(hyp, inputs, targets).map_err(err)?;
    let j = moment_jacobian(&gp, &g, derivs).map_err(err)?;
    if !derivs {
        return Ok(moments_only(&j, ["M", "S", "V"]));
    }
    let mut o = moment_outputs(&j, ["M", "S", "V"], ["m", "s"]);
    let h = (d + 2) * e;
    param_outputs(&mut o, &j, ["M", "S", "V"], (0, h), "X");
    param_outputs(&mut o, &j, ["M", "S", "V"], (h, n * d), "i");
    param_outputs(&mut o, &j, ["M", "S", "V"], (h + n * d, n * e), "t");
    Ok(o)
}

fn run_trig(case: &Value, kind: &str) -> Res<Outputs> {
    let g = gaussian(case, "inputs.m", "inputs.v")?;
    let i = indices(case, "inputs.i")?;
    let e = mat(case, "inputs.e")?.as_slice().to_vec();
    let d = g.dim();
    let j = match kind {
        "gSin" => moment_jacobian(&Sin::new(d, i, e).map_err(err)?, &g, false),
        "gTrig" => moment_jacobian(&Trig::new(d, i, e).map_err(err)?, &g, false),
        _ => moment_jacobian(&SinSat::new(d, i, e).map_err(err)?, &g, false),
    }
    .map_err(err)?;
    Ok(moment_outputs(&j, ["M", "V", "C"], ["m", "v"]))
}

fn policy_outputs<P: ExactMoments + Sync>(p: &P, case: &Value) -> Res<Outputs> {
    let g = gaussian(case, "inputs.m", "inputs.s")?;
    let want = vector(case, "inputs.p_vector")?;
    if want.as_slice() != p.params().as_slice() {
        return Err("policy parameter vector differs from inputs.p_vector".into());
    }
    let j = moment_jacobian(p, &g, true).map_err(err)?;
    let mut o = moment_outputs(&j, ["M", "S", "C"], ["m", "s"]);
    param_outputs(&mut o, &j, ["M", "S", "C"], (0, j.dp.ncols()), "p");
    Ok(o)
}

fn linear(case: &Value) -> Res<LinearPolicy> {
    LinearPolicy::new(
        mat(case, "inputs.policy.p.w")?,
        vector(case, "inputs.policy.p.b")?,
    )
    .map_err(err)
}

fn rbf(case: &Value) -> Res<RbfPolicy> {
    RbfPolicy::new(
        mat(case, "inputs.policy.p.hyp")?,
        mat(case, "inputs.policy.p.inputs")?,
        mat(case, "inputs.policy.p.targets")?,
    )
    .map_err(err)
}

fn max_u(case: &Value) -> Res<Vec<f64>> {
    Ok(mat(case, "inputs.policy.maxU")?.as_slice().to_vec())
}

fn run_cost<C: ExactMoments + Sync>(c: &C, case: &Value) -> Res<Outputs> {
    let g = gaussian(case, "inputs.m", "inputs.s")?;
    let d = g.dim();
    let j = moment_jacobian(c, &g, false).map_err(err)?;
    let mut o = Outputs::new();
    let as_dd = |row: DMatrix<f64>| DMatrix::from_column_slice(d, d, row.as_slice());
    o.insert("L".into(), DMatrix::from_element(1, 1, j.moments.mean[0]));
    o.insert("dLdm".into(), row_block(&j, &j.dm, 0));
    o.insert("dLds".into(), as_dd(row_block(&j, &j.ds, 0)));
    o.insert("S".into(), j.moments.cov.clone());
    o.insert("dSdm".into(), row_block(&j, &j.dm, 1));
    o.insert("dSds".into(), as_dd(row_block(&j, &j.ds, 1)));
    o.insert("C".into(), j.moments.io.clone());
    o.insert("dCdm".into(), row_block(&j, &j.dm, 2));
    o.insert("dCds".into(), row_block(&j, &j.ds, 2));
    Ok(o)
}

/// A scenario cost case: loss_cp and loss_pendulum (one link length `p`), loss_dp and
/// loss_cdp (`p` = the two link lengths), with the scenario's angle indices.
fn run_scenario_cost(case: &Value, function: &str) -> Res<Outputs> {
    let widths = mat(case, "inputs.cost.width")?.as_slice().to_vec();
    let target = vector(case, "inputs.cost.target")?;
    if number(case, "inputs.cost.expl")? != 0.0 {
        return Err("exploration bonus (cost.expl ≠ 0) is not supported".into());
    }
    let links = || -> Res<[f64; 2]> {
        match mat(case, "inputs.cost.p")?.as_slice() {
            &[l1, l2] => Ok([l1, l2]),
            other => Err(format!("cost.p {other:?}: two link lengths expected")),
        }
    };
    let (cost, expected_angles) = match function {
        "loss_cp" => (
            TrigSaturatingCost::cart_pole(number(case, "inputs.cost.p")?, target, widths),
            vec![3],
        ),
        "loss_pendulum" => (
            TrigSaturatingCost::pendulum(number(case, "inputs.cost.p")?, target, widths),
            vec![1],
        ),
        "loss_dp" => (
            TrigSaturatingCost::double_pendulum(links()?, target, widths),
            vec![2, 3],
        ),
        "loss_cdp" => (
            TrigSaturatingCost::cart_double_pendulum(links()?, target, widths),
            vec![4, 5],
        ),
        other => return Err(format!("no scenario cost {other}")),
    };
    let cost = cost.map_err(err)?;
    let angles = indices(case, "inputs.cost.angle")?;
    if angles != expected_angles {
        return Err(format!("cost.angle {angles:?} differs from the scenario's"));
    }
    let g = gaussian(case, "inputs.m", "inputs.s")?;
    let j = moment_jacobian(&cost, &g, false).map_err(err)?;
    let mut o = Outputs::new();
    o.insert("L".into(), DMatrix::from_element(1, 1, j.moments.mean[0]));
    o.insert("dLdm".into(), row_block(&j, &j.dm, 0));
    o.insert("dLds".into(), row_block(&j, &j.ds, 0));
    o.insert("S2".into(), j.moments.cov.clone());
    Ok(o)
}

/// An ODE case: the time derivative of the scenario's system (its default physical
/// parameters, which the case checks) at state z under a constant action u.
fn run_ode(system: &impl Dynamics, case: &Value) -> Res<Outputs> {
    let (z, u) = (vector(case, "inputs.z")?, vector(case, "inputs.u")?);
    if z.len() != system.state_dim() || u.len() != system.action_dim() {
        return Err(format!(
            "z {} / u {} do not fit the system",
            z.len(),
            u.len()
        ));
    }
    let mut dz = DVector::zeros(z.len());
    system.derivative(z.as_slice(), u.as_slice(), dz.as_mut_slice());
    Ok(Outputs::from([(
        "dz".to_string(),
        DMatrix::from_column_slice(z.len(), 1, dz.as_slice()),
    )]))
}

// ---------------------------------------------------------------- PILCO step graph

/// The scenario cost of a case: its `cost` inputs where given (value), otherwise the
/// scenario's standard cost (propagated, whose outputs do not depend on it).
fn scenario_cost(case: &Value) -> Res<TrigSaturatingCost> {
    if let Some(c) = case.pointer("/inputs/cost") {
        if c.get("expl").and_then(Value::as_f64).unwrap_or(0.0) != 0.0 {
            return Err("exploration bonus (cost.expl ≠ 0) is not supported".into());
        }
        let l = number(case, "inputs.cost.p")?;
        let widths = mat(case, "inputs.cost.width")?.as_slice().to_vec();
        let target = vector(case, "inputs.cost.target")?;
        return match field(case, "inputs.cost.fcn")?.as_str() {
            Some("loss_cp") => TrigSaturatingCost::cart_pole(l, target, widths),
            Some("loss_pendulum") => TrigSaturatingCost::pendulum(l, target, widths),
            other => return Err(format!("cost {other:?} is not supported")),
        }
        .map_err(err);
    }
    let pi = std::f64::consts::PI;
    match case.get("scenario").and_then(Value::as_str) {
        Some("pendulum") => {
            TrigSaturatingCost::pendulum(1.0, DVector::from_vec(vec![0.0, pi]), vec![0.5])
        }
        _ => TrigSaturatingCost::cart_pole(
            0.5,
            DVector::from_vec(vec![0.0, 0.0, 0.0, pi]),
            vec![0.25],
        ),
    }
    .map_err(err)
}

/// pilco-matlab's one-step graph (README §5.8) in the graph language
/// ([`pilco_graph`]): trig augmentation, the squashed RBF policy on the selected
/// augmented state, the GP on [selected augmented state; action], next state = x + Δ
/// on `difi` (Δ elsewhere), the scenario cost on the next state; the policy's
/// parameters are marked.
fn pilco_plan(case: &Value, policy_path: &str, d0: usize) -> Res<Plan> {
    let rbf = RbfPolicy::new(
        mat(case, &format!("{policy_path}.hyp"))?,
        mat(case, &format!("{policy_path}.inputs"))?,
        mat(case, &format!("{policy_path}.targets"))?,
    )
    .map_err(err)?;
    let policy = Squashed::new(rbf, max_u(case)?).map_err(err)?;
    let want = vector(case, "inputs.p_vector")?;
    if want.as_slice() != policy.params().as_slice() {
        return Err("policy parameter vector differs from inputs.p_vector".into());
    }
    let layout = PilcoLayout {
        state_dim: d0,
        angles: indices(case, "inputs.plant.angi")?,
        policy_inputs: indices(case, "inputs.plant.poli")?,
        dynamics_inputs: indices(case, "inputs.plant.dyni")?,
        differences: indices(case, "inputs.plant.difi")?,
    };
    let inputs = mat(case, "inputs.dynmodel.inputs")?;
    let targets = mat(case, "inputs.dynmodel.targets")?;
    let hyp = mat(case, "inputs.dynmodel.hyp")?;
    let fcn = field(case, "inputs.dynmodel.fcn")?.as_str().unwrap_or("");
    let cost = scenario_cost(case)?;
    let mut g = match (fcn, case.pointer("/inputs/dynmodel/induce")) {
        ("gp1d", Some(z)) => {
            let gp = SparseGp::new(inputs, targets, hyp, inducing(z)?).map_err(err)?;
            pilco_graph(&layout, policy, gp, cost)
        }
        ("gp0d", _) | ("gp1d", None) => pilco_graph(
            &layout,
            policy,
            Gp::new(inputs, targets, hyp).map_err(err)?,
            cost,
        ),
        (other, _) => return Err(format!("dynamics model {other} is not supported")),
    }
    .map_err(err)?;
    if let Some(gamma) = case.pointer("/inputs/cost/gamma").and_then(Value::as_f64) {
        g.discount(gamma);
    }
    g.compile(&[Strategy::Exact]).map_err(err)
}

fn run_propagated(case: &Value) -> Res<Outputs> {
    let x = gaussian(case, "inputs.m", "inputs.s")?;
    let d = x.dim();
    let plan = pilco_plan(case, "inputs.policy.p", d)?;
    let j = plan.step_jacobian(&x).map_err(err)?;
    let mut o = Outputs::new();
    o.insert(
        "Mnext".into(),
        DMatrix::from_column_slice(d, 1, j.next.mean().as_slice()),
    );
    o.insert("Snext".into(), j.next.cov().clone());
    o.insert("dMdm".into(), j.dm.rows(0, d).into_owned());
    o.insert("dSdm".into(), j.dm.rows(d, d * d).into_owned());
    o.insert("dMds".into(), j.ds.rows(0, d).into_owned());
    o.insert("dSds".into(), j.ds.rows(d, d * d).into_owned());
    o.insert("dMdp".into(), j.dp.rows(0, d).into_owned());
    o.insert("dSdp".into(), j.dp.rows(d, d * d).into_owned());
    Ok(o)
}

fn run_value(case: &Value) -> Res<Outputs> {
    let x0 = gaussian(case, "inputs.m0", "inputs.S0")?;
    let plan = pilco_plan(case, "inputs.p", x0.dim())?;
    let horizon = number(case, "inputs.H")? as usize;
    let (rollout, grad) = plan.rollout_with_gradient(&x0, horizon).map_err(err)?;
    let mut o = Outputs::new();
    o.insert("J".into(), DMatrix::from_element(1, 1, rollout.value));
    o.insert(
        "dJdp".into(),
        DMatrix::from_column_slice(grad.len(), 1, &grad),
    );
    let hyp = mat(case, "inputs.p.hyp")?;
    let centres = mat(case, "inputs.p.inputs")?;
    let (n, d) = centres.shape();
    let u = hyp.ncols();
    let h = (d + 2) * u;
    o.insert(
        "dJdp_struct.hyp".into(),
        DMatrix::from_column_slice(d + 2, u, &grad[..h]),
    );
    o.insert(
        "dJdp_struct.inputs".into(),
        DMatrix::from_column_slice(n, d, &grad[h..h + n * d]),
    );
    o.insert(
        "dJdp_struct.targets".into(),
        DMatrix::from_column_slice(n, u, &grad[h + n * d..]),
    );
    Ok(o)
}

/// A BLR fixture case (`blr.json`'s `fields`): features, the weight posterior and the
/// input, with the nine outputs of the GP fixtures (derivatives by dual numbers).
fn run_blr(case: &Value) -> Res<Outputs> {
    let spec = field(case, "inputs.features")?;
    let kind = spec
        .get("kind")
        .and_then(Value::as_str)
        .ok_or("features without kind")?;
    let features = match kind {
        "linear" => Features::linear(mat(case, "inputs.m")?.nrows()),
        "rbf" => Features::rbf(
            mat(case, "inputs.features.centres")?,
            vector(case, "inputs.features.log_lengthscales")?,
        ),
        "rff" => Features::rff(
            mat(case, "inputs.features.omega")?,
            vector(case, "inputs.features.phase")?,
        ),
        other => return Err(format!("unknown feature kind {other}")),
    }
    .map_err(err)?;
    let weight_mean = mat(case, "inputs.weight_mean")?;
    let (shape, data) = array(field(case, "inputs.weight_cov")?)?;
    let [f, f2, e] = shape[..] else {
        return Err(format!("weight_cov shape {shape:?}, expected [F, F, E]"));
    };
    let weight_cov = (0..e)
        .map(|a| DMatrix::from_fn(f, f2, |i, j| data[(i * f2 + j) * e + a]))
        .collect();
    let blr = Blr::new(
        features,
        weight_mean,
        weight_cov,
        vector(case, "inputs.noise_var")?,
    )
    .map_err(err)?;
    let g = gaussian(case, "inputs.m", "inputs.s")?;
    // RBF features take the GP's hand-derived fast path (a unit test checks it
    // against the duals); the other kinds the dual-number Jacobian.
    let j = match blr.input_jacobian(&g) {
        Some(fast) => fast,
        None => moment_jacobian(&blr, &g, false),
    }
    .map_err(err)?;
    Ok(moment_outputs(&j, ["M", "S", "V"], ["m", "s"]))
}

fn run(function: &str, case: &Value) -> Res<Outputs> {
    match function {
        "gp0" => run_gp(case, false, false),
        "gp0d" => run_gp(case, true, false),
        "gp1" => run_gp(case, false, true),
        "gp1d" => run_gp(case, true, true),
        "gp2" => run_gp2(case, false),
        "gp2d" => run_gp2(case, true),
        "gSin" | "gTrig" | "gSat" => run_trig(case, function),
        "conlin" => policy_outputs(&linear(case)?, case),
        "congp" => policy_outputs(&rbf(case)?, case),
        "conCat_conlin_gSat" => policy_outputs(
            &Squashed::new(linear(case)?, max_u(case)?).map_err(err)?,
            case,
        ),
        "conCat_congp_gSat" => {
            policy_outputs(&Squashed::new(rbf(case)?, max_u(case)?).map_err(err)?, case)
        }
        "lossSat" => run_cost(
            &SaturatingCost::new(vector(case, "inputs.cost.z")?, mat(case, "inputs.cost.W")?)
                .map_err(err)?,
            case,
        ),
        "lossQuad" => run_cost(
            &QuadraticCost::new(vector(case, "inputs.cost.z")?, mat(case, "inputs.cost.W")?)
                .map_err(err)?,
            case,
        ),
        "loss_cp" | "loss_pendulum" | "loss_dp" | "loss_cdp" => run_scenario_cost(case, function),
        "propagated" => run_propagated(case),
        "value" => run_value(case),
        "blr" => run_blr(case),
        "dynamics_dp" => run_ode(&DoublePendulum::default(), case),
        "dynamics_cdp" => run_ode(&CartDoublePendulum::default(), case),
        other => Err(format!("unknown function {other}")),
    }
}

// ---------------------------------------------------------------- comparison

/// Tolerance for an output of a function (fixture README §7).
fn tolerance(function: &str, output: &str) -> f64 {
    match function {
        "gp0" | "gp0d" | "gp1" | "gp1d" | "gp2" | "gp2d" | "congp" | "conCat_congp_gSat" => {
            if output.starts_with('S') || output.starts_with("dS") {
                1e-7
            } else {
                1e-9
            }
        }
        "propagated" => 1e-9,
        "blr" => 1e-10,
        "value" => {
            if output.starts_with("dJdp") {
                1e-6
            } else {
                1e-7
            }
        }
        _ => 1e-11,
    }
}

/// Is this output a derivative with respect to a covariance (compare symmetrised)?
fn wrt_covariance(name: &str) -> bool {
    name.starts_with('d') && (name.ends_with("ds") || name.ends_with("dv"))
}

/// Gsym of §4.2: a [D, D] matrix is symmetrised itself; a [r, D²] matrix row by row
/// over (a, b) with column a + D b.
fn gsym(m: &DMatrix<f64>, d: usize) -> DMatrix<f64> {
    if m.nrows() == d && m.ncols() == d {
        return (m + m.transpose()) * 0.5;
    }
    let mut out = m.clone();
    for r in 0..m.nrows() {
        for a in 0..d {
            for b in 0..d {
                out[(r, a + d * b)] = 0.5 * (m[(r, a + d * b)] + m[(r, b + d * a)]);
            }
        }
    }
    out
}

fn input_dim(case: &Value) -> Option<usize> {
    ["inputs.s", "inputs.v"]
        .iter()
        .find_map(|p| mat(case, p).ok())
        .map(|m| m.nrows())
}

/// The absolute limit for fixture arrays that are zero (README §7), and the largest
/// entry below which an array counts as zero up to rounding.
const ZERO_ARRAY: f64 = 1e-12;

/// err(Y) of §7 after Gsym for covariance derivatives, and the limit it must meet:
/// `tol` relative, or an absolute 1e-12 where the fixture array is zero (up to
/// rounding: every entry below 1e-12).
fn compare(
    name: &str,
    ours: &DMatrix<f64>,
    want: &DMatrix<f64>,
    d: Option<usize>,
    tol: f64,
    floor: f64,
) -> Res<(f64, f64)> {
    if ours.shape() != want.shape() {
        return Err(format!(
            "{name}: shape {:?}, fixture {:?}",
            ours.shape(),
            want.shape()
        ));
    }
    let (a, b) = match (wrt_covariance(name), d) {
        (true, Some(d)) => (gsym(ours, d), gsym(want, d)),
        _ => (ours.clone(), want.clone()),
    };
    if a.iter().any(|x| !x.is_finite()) {
        return Err(format!("{name}: non-finite output"));
    }
    let diff = (a - &b).amax();
    let scale = b.amax().max(floor);
    // A fixture array that is zero up to its oracle's rounding (BLR's dVds for linear
    // features: V = s⁻¹·s·μ does not depend on s, and the oracle's entries are 1e-15)
    // is compared absolutely, as README §7 does for arrays that are exactly zero.
    Ok(if scale < ZERO_ARRAY {
        (diff, ZERO_ARRAY)
    } else {
        (diff / scale, tol)
    })
}

/// The scale below which an output is compared absolutely because it is computed as
/// a difference of larger terms: a saturating cost's variance is E[e²] − E[e]² with
/// e = exp(−½ (x − z)ᵀ W (x − z)) and E[e] = 1 − L, so when it is small beside
/// (1 − L)² (a belief tight around the target) one rounding of either term moves it
/// relatively by ε (1 − L)² / Var, in pilco-matlab as here (a near-target loss_dp
/// case: Var = 7.4e-9, the oracle's own relative rounding 1.3e-8). Those outputs are
/// compared relative to (1 − L)²; every other output has no floor.
fn cancellation_floor(function: &str, output: &str, case: &Value) -> Res<f64> {
    let mean = match (function, output) {
        ("lossSat", "S") | ("loss_cp" | "loss_pendulum" | "loss_dp" | "loss_cdp", "S2") => "L",
        _ => return Ok(0.0),
    };
    let l = matrix(reference(case, mean).ok_or("missing reference")?)?;
    Ok((1.0 - l[(0, 0)]).powi(2))
}

/// The output names of a case; nested objects (value's `dJdp_struct`) give dotted
/// names such as `dJdp_struct.hyp`.
fn output_names(v: &Value, prefix: &str, out: &mut Vec<String>) {
    if let Some(obj) = v.as_object() {
        for (k, x) in obj {
            let name = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            if x.get("shape").is_some() {
                out.push(name);
            } else {
                output_names(x, &name, out);
            }
        }
    }
}

/// The reference for an output: the fixture's, or its `corrected` value where given.
fn reference<'a>(case: &'a Value, name: &str) -> Option<&'a Value> {
    let pointer = format!("/{}", name.replace('.', "/"));
    case.get("corrected")
        .and_then(|c| c.pointer(&pointer))
        .or_else(|| case.get("outputs").and_then(|o| o.pointer(&pointer)))
}

/// Outputs in the fixture's encoding, dotted names nested again.
fn encode_outputs(ours: &Outputs) -> Value {
    let mut root = Map::new();
    for (k, v) in ours {
        let parts: Vec<&str> = k.split('.').collect();
        let mut cur = &mut root;
        for part in &parts[..parts.len() - 1] {
            cur = cur
                .entry(part.to_string())
                .or_insert_with(|| Value::Object(Map::new()))
                .as_object_mut()
                .expect("nested output object");
        }
        cur.insert(parts[parts.len() - 1].to_string(), encode_matrix(v));
    }
    Value::Object(root)
}

struct Summary {
    function: String,
    cases: usize,
    passed: usize,
    max_err: f64,
    messages: Vec<String>,
    written: Value,
}

fn check_file(path: &Path) -> Summary {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut s = Summary {
        function: name.trim_end_matches(".json").to_string(),
        cases: 0,
        passed: 0,
        max_err: 0.0,
        messages: Vec::new(),
        written: Value::Null,
    };
    let file = match Fixture::read(path) {
        Ok(f) => f,
        Err(e) => {
            s.cases = 1;
            s.max_err = f64::INFINITY;
            s.messages.push(format!("{name}: {e}"));
            return s;
        }
    };
    s.function = file.function.clone();
    let cases = file.cases;
    let (function, own) = (file.function.clone(), file.tolerance);
    let tolerance_of = |key: &str| own.unwrap_or_else(|| tolerance(&function, key));
    let mut out_cases = Vec::new();
    for case in &cases {
        s.cases += 1;
        let id = case
            .get("id")
            .and_then(Value::as_str)
            .unwrap_or("?")
            .to_string();
        let result = run(&s.function, case).and_then(|ours| {
            let mut expected = Vec::new();
            output_names(
                case.get("outputs").ok_or("case without outputs")?,
                "",
                &mut expected,
            );
            if expected.is_empty() {
                return Err("case without outputs".into());
            }
            let d = input_dim(case);
            let mut worst = 0.0f64;
            let mut bad = Vec::new();
            for key in &expected {
                let computed = ours
                    .get(key)
                    .ok_or(format!("output {key} is not computed"))?;
                let want = matrix(reference(case, key).ok_or("missing reference")?)?;
                let floor = cancellation_floor(&s.function, key, case)?;
                let (e, limit) = compare(key, computed, &want, d, tolerance_of(key), floor)?;
                worst = worst.max(e);
                if e.is_nan() || e > limit {
                    bad.push(format!("{key} err {e:.3e}"));
                }
            }
            Ok((ours, worst, bad))
        });
        match result {
            Ok((ours, worst, bad)) => {
                s.max_err = s.max_err.max(worst);
                if bad.is_empty() {
                    s.passed += 1;
                } else {
                    s.messages.push(format!("{id}: {}", bad.join(", ")));
                }
                out_cases.push(json!({"id": id, "outputs": encode_outputs(&ours)}));
            }
            Err(e) => {
                s.max_err = f64::INFINITY;
                s.messages.push(format!("{id}: {e}"));
            }
        }
    }
    s.written = json!({"function": s.function, "cases": out_cases});
    s
}

/// Runs as a plain program (`harness = false` in Cargo.toml), so that its one line per
/// function is always shown, also when every case passes; exits non-zero on any
/// failure.
fn main() {
    let dir = std::env::var_os("PROPEL_CONFORMANCE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/conformance")
        });
    let out = std::env::var_os("PROPEL_CONFORMANCE_OUT").map(PathBuf::from);
    let mut files: Vec<PathBuf> = match std::fs::read_dir(&dir) {
        Ok(entries) => entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "json"))
            .collect(),
        Err(e) => fail(&format!("cannot read {}: {e}", dir.display())),
    };
    files.sort();
    if files.is_empty() {
        fail(&format!("no fixture files in {}", dir.display()));
    }
    if let Some(o) = &out
        && let Err(e) = std::fs::create_dir_all(o)
    {
        fail(&format!("cannot create {}: {e}", o.display()));
    }
    let mut failures = Vec::new();
    let (mut passed, mut failed) = (0, 0);
    for path in &files {
        let s = check_file(path);
        let stem = path.file_stem().map(|f| f.to_string_lossy().into_owned());
        let file = stem
            .filter(|f| *f != s.function)
            .map(|f| format!(" ({f}.json)"))
            .unwrap_or_default();
        println!(
            "conformance {}{file}: {} cases, {} passed, {} failed, max rel err {:.3e}",
            s.function,
            s.cases,
            s.passed,
            s.cases - s.passed,
            s.max_err
        );
        passed += s.passed;
        failed += s.cases - s.passed;
        if let Some(o) = &out {
            let target = o.join(path.file_name().unwrap_or_default());
            let written = serde_json::to_string(&s.written).map_err(|e| e.to_string());
            if let Err(e) =
                written.and_then(|t| std::fs::write(&target, t).map_err(|e| e.to_string()))
            {
                failures.push(format!("cannot write {}: {e}", target.display()));
            }
        }
        failures.extend(s.messages);
    }
    println!("conformance: {passed} passed, {failed} failed");
    if !failures.is_empty() {
        fail(&format!("conformance failures:\n{}", failures.join("\n")));
    }
}

fn fail(message: &str) -> ! {
    eprintln!("{message}");
    std::process::exit(1)
}
