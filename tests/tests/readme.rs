//! The README's "Using the model" Rust example, compiled and run as written (extracted
//! by `build.rs`), from the repository root as the README implies.

#[test]
fn readme_rust_example_runs() -> Result<(), Box<dyn std::error::Error>> {
    std::env::set_current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))?;
    include!(concat!(env!("OUT_DIR"), "/readme.rs"));
    Ok(())
}
