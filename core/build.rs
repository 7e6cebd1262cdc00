//! ALE (the `atari` feature) is C++: its static library needs the C++ runtime.
fn main() {
    if std::env::var_os("CARGO_FEATURE_ATARI").is_some() {
        println!("cargo:rustc-link-lib=stdc++");
    }
}
