use propel::costs::QuadraticCost;

fn main() {
    let quad = QuadraticCost::new(nalgebra::DVector::zeros(2), nalgebra::DMatrix::identity(2, 2)).unwrap();
    let _ = propel::graph! {
        state x: 2;
        next x;
        cost quad(x);
        mark policy;
    };
}
