use propel::costs::QuadraticCost;
use propel::policies::LinearPolicy;

fn main() {
    let policy = LinearPolicy::new(nalgebra::DMatrix::zeros(1, 2), nalgebra::DVector::zeros(1)).unwrap();
    let quad = QuadraticCost::new(nalgebra::DVector::zeros(2), nalgebra::DMatrix::identity(2, 2)).unwrap();
    let _ = propel::graph! {
        state x: 2;
        u = policy(y);
        next x;
        cost quad(x);
    };
}
