//! Extracts the README's Rust example (its one ```rust block) into `$OUT_DIR/readme.rs`,
//! so `tests/readme.rs` compiles and runs it exactly as written.

fn main() {
    let readme = concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md");
    println!("cargo::rerun-if-changed={readme}");
    let text = std::fs::read_to_string(readme).expect("README.md at the repository root");
    let blocks: Vec<&str> = text
        .split("```rust\n")
        .skip(1)
        .filter_map(|b| b.split_once("\n```").map(|(code, _)| code))
        .collect();
    assert_eq!(
        blocks.len(),
        1,
        "README.md: expected one ```rust block, found {}",
        blocks.len()
    );
    let out = std::path::Path::new(&std::env::var("OUT_DIR").unwrap()).join("readme.rs");
    std::fs::write(out, format!("{{\n{}\n}}\n", blocks[0])).unwrap();
}
