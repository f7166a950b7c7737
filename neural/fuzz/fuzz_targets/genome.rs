//! Arbitrary bytes into the genome reader; every genome it accepts must
//! round-trip and evaluate to finite outputs on inputs taken from the rest of
//! the bytes. `cargo fuzz run genome` (see neural/fuzz/README.md).
#![no_main]

use libfuzzer_sys::fuzz_target;
use neural::{Genome, Network};

fuzz_target!(|data: &[u8]| {
    // First byte: where the document ends; the rest after it feeds inputs.
    let Some((&split, rest)) = data.split_first() else { return };
    let cut = (usize::from(split) * rest.len()) / 255;
    let (doc, tail) = rest.split_at(cut.min(rest.len()));
    let Ok(text) = std::str::from_utf8(doc) else { return };
    let Ok(genome) = Genome::from_json(text) else { return };
    assert_eq!(Genome::from_json(&genome.to_json()).as_ref(), Ok(&genome));
    let net = Network::new(&genome);
    let mut state = net.new_state();
    let mut out = vec![0.0; net.outputs()];
    let mut values = tail
        .chunks(8)
        .map(|c| {
            let mut b = [0u8; 8];
            b[..c.len()].copy_from_slice(c);
            f64::from_le_bytes(b)
        })
        .filter(|v| v.is_finite());
    for _ in 0..4 {
        let inputs: Vec<f64> = (0..net.inputs()).map(|_| values.next().unwrap_or(0.5)).collect();
        net.step(&mut state, &inputs, &mut out).expect("inputs are finite and sized");
        assert!(out.iter().all(|v| v.is_finite()), "{out:?}");
    }
});
