//! `include/evoctf.h` is what cbindgen makes of `src/ffi.rs` today. After a
//! change to the C interface, `EVOCTF_BLESS=1 cargo test -p evoctf-runtime
//! --test header` writes the new header; commit it.

use std::path::Path;

#[test]
fn the_committed_header_is_what_cbindgen_generates() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_crate(dir)
        .with_config(config)
        .generate()
        .expect("cbindgen reads src/ffi.rs")
        .write(&mut generated);
    let generated = String::from_utf8(generated).unwrap();
    let path = dir.join("include/evoctf.h");
    if std::env::var_os("EVOCTF_BLESS").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == generated,
        "include/evoctf.h is out of date; run EVOCTF_BLESS=1 cargo test -p evoctf-runtime --test header and commit it"
    );
}
