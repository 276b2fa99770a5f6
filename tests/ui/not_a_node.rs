use propel::costs::QuadraticCost;

fn main() {
    let quad = QuadraticCost::new(nalgebra::DVector::zeros(2), nalgebra::DMatrix::identity(2, 2)).unwrap();
    let speed = 3.0;
    let _ = propel::graph! {
        state x: 2;
        y = speed(x);
        next y;
        cost quad(y);
    };
}
