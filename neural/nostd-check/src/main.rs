//! Reads `{"genomes": [evoctf-genome/1 text, ...], "frames": [[input, ...], ...]}`
//! on stdin, runs every genome from its initial state through every frame,
//! and prints `{"std": bool, "outputs": [[[out, ...] per frame] per genome]}`
//! with every output as its exact bit pattern (u64), so the comparison in
//! `neural/tests/no_std.rs` is bit for bit.

use std::io::Read;

fn main() -> Result<(), String> {
    let mut text = String::new();
    std::io::stdin()
        .read_to_string(&mut text)
        .map_err(|e| format!("stdin: {e}"))?;
    let input: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("input: {e}"))?;
    let frames: Vec<Vec<f64>> =
        serde_json::from_value(input["frames"].clone()).map_err(|e| format!("frames: {e}"))?;
    let mut all = Vec::new();
    for (i, g) in input["genomes"]
        .as_array()
        .ok_or("genomes: not an array")?
        .iter()
        .enumerate()
    {
        let g = g.as_str().ok_or(format!("genomes[{i}]: not a string"))?;
        let genome = neural::Genome::from_json(g).map_err(|e| format!("genomes[{i}]: {e}"))?;
        let net = neural::Network::new(&genome);
        let mut state = net.new_state();
        let mut outs = Vec::new();
        for (t, f) in frames.iter().enumerate() {
            let o = net
                .step_vec(&mut state, f)
                .map_err(|e| format!("genomes[{i}], frame {t}: {e}"))?;
            outs.push(o.iter().map(|v| v.to_bits()).collect::<Vec<u64>>());
        }
        all.push(outs);
    }
    println!(
        "{}",
        serde_json::json!({ "std": neural::STD, "outputs": all })
    );
    Ok(())
}
