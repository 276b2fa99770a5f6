use nalgebra::{DMatrix, DVector};
use propel::belief::Gaussian;
use propel::models::{Gp, MomentWorkspace};
fn main() {
    let n = 250;
    let d = 6;
    let e = 4;
    let x = DMatrix::from_fn(n, d, |i, k| (((i * 7 + k * 13) % 17) as f64) / 4.0 - 2.0);
    let y = DMatrix::from_fn(n, e, |i, a| (x[(i, a)]).sin());
    let mut hyp = DMatrix::zeros(d + 2, e);
    for a in 0..e {
        hyp[(d + 1, a)] = -3.0;
    }
    let gp = Gp::new(x, y, hyp).unwrap();
    let s = DMatrix::identity(d, d) * 0.1;
    let g = Gaussian::new(DVector::zeros(d), s).unwrap();
    let mut ws = MomentWorkspace::new();
    let deriv = std::env::args().nth(1).is_some();
    let mut best = std::time::Duration::MAX;
    for _ in 0..20 {
        let t = std::time::Instant::now();
        for _ in 0..30 {
            if deriv {
                gp.moment_jacobian(&g, &mut ws).unwrap();
            } else {
                gp.moments_fast(&g, &mut ws).unwrap();
            }
        }
        best = best.min(t.elapsed() / 30);
    }
    println!("{:?} per call (best batch)", best);
}
