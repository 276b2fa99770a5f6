fn main() {
    let _ = propel::graph! {
        state x: 2;
        next x;
    };
}
