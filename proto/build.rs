//! Compiles `evoctf.proto` with protox (pure Rust), so building needs no
//! `protoc` on the machine.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=evoctf.proto");
    let fds = protox::compile(["evoctf.proto"], ["."])?;
    tonic_prost_build::configure().compile_fds(fds)?;
    Ok(())
}
