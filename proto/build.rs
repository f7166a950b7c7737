//! Compiles `evoctf.proto` with protox (pure Rust), so building needs no
//! `protoc` on the machine.
fn main() -> Result<(), Box<dyn std::error::Error>> {
    println!("cargo:rerun-if-changed=evoctf.proto");
    let fds = protox::compile(["evoctf.proto"], ["."])?;
    // The service's client and server only with the `grpc` feature.
    let grpc = std::env::var_os("CARGO_FEATURE_GRPC").is_some();
    tonic_prost_build::configure()
        .build_client(grpc)
        .build_server(grpc)
        .compile_fds(fds)?;
    Ok(())
}
