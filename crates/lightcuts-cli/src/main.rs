//! The `lightcuts` command-line renderer (placeholder: being written).
fn main() {}
