//! `evoctf step`: a genome as a stream filter, inputs in, outputs out.

use anyhow::{Context, Result, bail};
use neural::{Genome, Network};
use std::io::{BufRead, Write};
use std::path::Path;

/// Reads a genome file, naming the file in every error.
pub fn read_genome(path: &Path) -> Result<Genome> {
    Ok(read_document(path)?.genome)
}

/// Reads a genome file with its metadata, naming the file in every error.
pub fn read_document(path: &Path) -> Result<neural::GenomeDocument> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read genome file {}", path.display()))?;
    neural::GenomeDocument::from_json(&text)
        .with_context(|| format!("invalid genome in {}", path.display()))
}

pub fn run(
    genome: &Path,
    engine: neural::Engine,
    input: impl BufRead,
    mut output: impl Write,
) -> Result<()> {
    let genome = read_genome(genome)?;
    let net = Network::new(&genome);
    let mut state = net.new_state();
    let mut out = vec![0.0; net.outputs()];
    for (i, line) in input.lines().enumerate() {
        let number = i + 1;
        let line = line.with_context(|| format!("cannot read line {number} of stdin"))?;
        if line.trim().is_empty() {
            continue;
        }
        let inputs: Vec<f64> = serde_json::from_str(&line).with_context(|| {
            format!(
                "line {number}: expected a JSON array of {} numbers",
                net.inputs()
            )
        })?;
        if inputs.len() != net.inputs() {
            bail!(
                "line {number}: expected {} inputs, found {}",
                net.inputs(),
                inputs.len()
            );
        }
        net.step_engine_f64(engine, &mut state, &inputs, &mut out)
            .with_context(|| format!("line {number}"))?;
        serde_json::to_writer(&mut output, &out).context("cannot write to stdout")?;
        writeln!(output).context("cannot write to stdout")?;
        output.flush().context("cannot write to stdout")?;
    }
    Ok(())
}
