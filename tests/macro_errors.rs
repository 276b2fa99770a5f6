//! Misuse of `graph!` is a compile error that points at the user's tokens; the
//! messages are pinned by trybuild snapshots in `tests/ui/`.

#[test]
fn graph_macro_misuse_is_a_spanned_compile_error() {
    let t = trybuild::TestCases::new();
    t.compile_fail("tests/ui/*.rs");
}
