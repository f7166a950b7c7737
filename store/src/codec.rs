//! How the store keeps a genome's body: its compact form (the binary form
//! the wire uses, [`proto::genome_to_compact`]: only the non-zero weights),
//! zstd-compressed. An offspring is compressed with its parent's compact
//! form as the dictionary, so it costs little more than the weights its
//! mutation changed; a genome whose chain of such bases would grow longer
//! than [`MAX_DEPTH`] is compressed on its own, so no read decompresses
//! more than `MAX_DEPTH + 1` bodies.
//!
//! A body is one codec byte, the length of the compact form (u32,
//! little-endian), then one plain zstd frame with its checksum (so
//! `zstd -d -D BASE` reads it, and a damaged byte is caught).

/// A body compressed on its own.
const ALONE: u8 = 1;
/// A body compressed against its base's compact form.
const AGAINST_BASE: u8 = 2;

/// The longest chain of bases a body may rest on.
pub const MAX_DEPTH: u32 = 64;

/// zstd's level. Measured on offspring of the default mutation: level 6
/// gives 197 bytes in 29 µs a genome, level 19 199 bytes in 263 µs (its
/// context alone is costly to make), level 3 206 bytes in 27 µs.
const LEVEL: i32 = 6;

/// The largest compact form read back (a genome at the neuron limit with
/// every weight present is about 20 MiB as JSON, less in binary).
const MAX_COMPACT: usize = 32 * 1024 * 1024;

/// A body that does not read back, and why.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CodecError(String);

/// Compresses compact forms; one context serves many genomes (making a
/// zstd context costs more than compressing one small body).
pub struct Encoder {
    z: zstd::bulk::Compressor<'static>,
}

impl std::fmt::Debug for Encoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Encoder")
    }
}

impl Encoder {
    pub fn new() -> Result<Encoder, CodecError> {
        let mut z = zstd::bulk::Compressor::new(LEVEL).map_err(zstd_error)?;
        z.include_checksum(true).map_err(zstd_error)?;
        Ok(Encoder { z })
    }

    /// The body of a compact form, compressed against `base`'s compact
    /// form when given.
    pub fn encode(&mut self, compact: &[u8], base: Option<&[u8]>) -> Result<Vec<u8>, CodecError> {
        // An empty dictionary is none.
        self.z
            .set_dictionary(LEVEL, base.unwrap_or_default())
            .map_err(zstd_error)?;
        let frame = self.z.compress(compact).map_err(zstd_error)?;
        let len = u32::try_from(compact.len())
            .map_err(|_| CodecError(format!("{} bytes is too long", compact.len())))?;
        let mut body = Vec::with_capacity(5 + frame.len());
        body.push(if base.is_some() { AGAINST_BASE } else { ALONE });
        body.extend_from_slice(&len.to_le_bytes());
        body.extend_from_slice(&frame);
        Ok(body)
    }
}

fn zstd_error(e: std::io::Error) -> CodecError {
    CodecError(format!("zstd: {e}"))
}

/// Compresses one compact form, against `base`'s compact form when given.
pub fn encode(compact: &[u8], base: Option<&[u8]>) -> Result<Vec<u8>, CodecError> {
    Encoder::new()?.encode(compact, base)
}

/// Whether a body was compressed against a base.
#[cfg(test)]
fn needs_base(body: &[u8]) -> bool {
    body.first() == Some(&AGAINST_BASE)
}

/// The compact form a body holds; `base` is its base's compact form, for a
/// body that [`needs_base`].
pub fn decode(body: &[u8], base: Option<&[u8]>) -> Result<Vec<u8>, CodecError> {
    let (&codec, rest) = body
        .split_first()
        .ok_or_else(|| CodecError("empty body".into()))?;
    let (len, frame) = rest
        .split_first_chunk::<4>()
        .ok_or_else(|| CodecError("body too short for its length".into()))?;
    let len = u32::from_le_bytes(*len) as usize;
    if len > MAX_COMPACT {
        return Err(CodecError(format!(
            "a compact form of {len} bytes is too long"
        )));
    }
    let fail = |e: std::io::Error| CodecError(format!("zstd: {e}"));
    let mut z = match (codec, base) {
        (ALONE, _) => zstd::bulk::Decompressor::new(),
        (AGAINST_BASE, Some(dict)) => zstd::bulk::Decompressor::with_dictionary(dict),
        (AGAINST_BASE, None) => return Err(CodecError("its base is missing".into())),
        (other, _) => return Err(CodecError(format!("unknown codec {other}"))),
    }
    .map_err(fail)?;
    let compact = z.decompress(frame, len).map_err(fail)?;
    if compact.len() != len {
        return Err(CodecError(format!(
            "{} bytes decompressed, {len} expected",
            compact.len()
        )));
    }
    Ok(compact)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn lineage(n: usize) -> Vec<neural::Genome> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut g = neural::random_genome(150, 2, &Default::default(), &mut rng).unwrap();
        let mut out = Vec::new();
        for _ in 0..n {
            g = neural::mutate(&g, &Default::default(), &mut rng);
            out.push(g.clone());
        }
        out
    }

    #[test]
    fn a_lineage_reads_back_exactly_and_an_offspring_costs_a_fraction() {
        let genomes = lineage(20);
        let mut alone = 0;
        let mut against = 0;
        let mut reused = Encoder::new().unwrap();
        for pair in genomes.windows(2) {
            let (parent, child) = (
                proto::genome_to_compact(&pair[0]),
                proto::genome_to_compact(&pair[1]),
            );
            let a = encode(&child, None).unwrap();
            let d = encode(&child, Some(&parent)).unwrap();
            // One context for many: the same bodies as a fresh one each.
            assert_eq!(reused.encode(&child, Some(&parent)).unwrap(), d);
            assert_eq!(reused.encode(&child, None).unwrap(), a);
            assert!(!needs_base(&a) && needs_base(&d));
            assert_eq!(decode(&a, None).unwrap(), child);
            assert_eq!(decode(&d, Some(&parent)).unwrap(), child);
            let back = proto::genome_from_compact(&decode(&d, Some(&parent)).unwrap()).unwrap();
            assert_eq!(back.to_json(), pair[1].to_json());
            alone += a.len();
            against += d.len();
        }
        assert!(
            against * 3 < alone,
            "against the parent {against} bytes, alone {alone}"
        );
    }

    #[test]
    fn damaged_bodies_are_errors_that_say_why() {
        let g = proto::genome_to_compact(&lineage(1)[0]);
        let body = encode(&g, Some(&g)).unwrap();
        for (bad, why) in [
            (Vec::new(), "empty"),
            (vec![ALONE, 1], "too short"),
            (vec![9, 0, 0, 0, 0], "unknown codec"),
        ] {
            let e = decode(&bad, None).unwrap_err().to_string();
            assert!(e.contains(why), "{e}");
        }
        assert!(
            decode(&body, None)
                .unwrap_err()
                .to_string()
                .contains("base is missing")
        );
        let mut flipped = body.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 0x55;
        assert!(
            decode(&flipped, Some(&g)).is_err(),
            "the checksum catches a flipped byte"
        );
        let mut long = body;
        long[1..5].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(
            decode(&long, Some(&g))
                .unwrap_err()
                .to_string()
                .contains("too long")
        );
    }
}
