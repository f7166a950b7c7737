//! The genome exchange format `evoctf-genome/1` (docs/MODEL.md §2).
//!
//! A versioned, self-describing JSON document, never a binary dump: a genome
//! exported today can be read by any later version of evoctf and by any
//! other program. Reading is strict: an unknown field, kind or format, a
//! wrong count, a delay out of range or an oversized document is an error
//! that names the field and the reason.

use crate::genome::{Genome, GenomeError, Kind, Neuron, invalid};
use alloc::{
    format,
    string::{String, ToString},
    vec::Vec,
};
use serde::{Deserialize, Serialize};

/// The value of the `format` field.
pub const FORMAT: &str = "evoctf-genome/1";

/// Largest genome document accepted, in bytes. A genome at the neuron limit
/// with every weight present at full precision is about 20 MiB.
pub const MAX_DOCUMENT_BYTES: usize = 32 * 1024 * 1024;

/// Where a genome came from. Optional, and ignored by evaluation, but for
/// `engine`, which says what its run computed it with (a robot runs it on
/// that engine).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Meta {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generation: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fitness: Option<f64>,
    /// The engine its run computed it with (docs/MODEL.md §7), which it
    /// acts as evolved on; absent: engine 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<crate::Engine>,
}

/// A genome with its optional metadata: what one `evoctf-genome/1` file holds.
#[derive(Debug, Clone, PartialEq)]
pub struct GenomeDocument {
    pub genome: Genome,
    pub meta: Option<Meta>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDocument {
    format: String,
    inputs: usize,
    max_delay: u64,
    neurons: Vec<RawNeuron>,
    outputs: Vec<usize>,
    weights: Vec<Vec<f64>>,
    #[serde(default)]
    meta: Option<Meta>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawNeuron {
    kind: Kind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    delay: Option<u64>,
}

#[derive(Serialize)]
struct OutDocument<'a> {
    format: &'static str,
    inputs: usize,
    max_delay: u8,
    neurons: Vec<RawNeuron>,
    outputs: &'a [usize],
    weights: DenseRows<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    meta: Option<&'a Meta>,
}

/// W as the document writes it: every row dense, `N + 1` numbers, written
/// from the sparse rows as they are serialised (no dense copy is made).
struct DenseRows<'a>(&'a Genome);

/// One sparse row written dense, `columns` numbers.
struct DenseRow<'a> {
    row: &'a [crate::Weight],
    columns: usize,
}

impl Serialize for DenseRows<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let columns = self.0.columns();
        let mut seq = s.serialize_seq(Some(self.0.rows().len()))?;
        for row in self.0.rows() {
            seq.serialize_element(&DenseRow { row, columns })?;
        }
        seq.end()
    }
}

impl Serialize for DenseRow<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(self.columns))?;
        let mut listed = self.row.iter().peekable();
        for m in 0..self.columns {
            let w = match listed.peek() {
                Some(&&(c, w)) if c == m => {
                    listed.next();
                    w
                }
                _ => 0.0,
            };
            seq.serialize_element(&w)?;
        }
        seq.end()
    }
}

impl GenomeDocument {
    /// Reads an `evoctf-genome/1` document.
    pub fn from_json(text: &str) -> Result<GenomeDocument, GenomeError> {
        if text.len() > MAX_DOCUMENT_BYTES {
            return Err(GenomeError::TooLarge {
                bytes: text.len(),
                limit: MAX_DOCUMENT_BYTES,
            });
        }
        let mut de = serde_json::Deserializer::from_str(text);
        let raw: RawDocument = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let path = e.path().to_string();
            GenomeError::Malformed {
                path: if path == "." { "genome".into() } else { path },
                message: e.into_inner().to_string(),
            }
        })?;
        de.end().map_err(|e| GenomeError::Malformed {
            path: "genome".into(),
            message: e.to_string(),
        })?;
        raw.into_document()
    }

    /// Writes the document as compact JSON. Numbers are written in their
    /// shortest form that reads back to the same `f64`, so a genome
    /// round-trips exactly.
    pub fn to_json(&self) -> String {
        to_json(&self.genome, self.meta.as_ref())
    }
}

impl RawDocument {
    fn into_document(self) -> Result<GenomeDocument, GenomeError> {
        if self.format != FORMAT {
            return Err(invalid(
                "format",
                format!("expected \"{FORMAT}\", found \"{}\"", self.format),
            ));
        }
        if self.inputs == 0 || self.inputs > crate::MAX_INPUTS {
            return Err(invalid(
                "inputs",
                format!(
                    "must be within 1..={}, found {}",
                    crate::MAX_INPUTS,
                    self.inputs
                ),
            ));
        }
        let max_delay = u8::try_from(self.max_delay)
            .ok()
            .filter(|d| (1..=crate::MAX_DELAY).contains(d))
            .ok_or_else(|| {
                invalid(
                    "max_delay",
                    format!(
                        "must be within 1..={}, found {}",
                        crate::MAX_DELAY,
                        self.max_delay
                    ),
                )
            })?;
        if self.neurons.len() > crate::MAX_NEURONS {
            return Err(invalid(
                "neurons",
                format!(
                    "{} neurons is more than the limit of {}",
                    self.neurons.len(),
                    crate::MAX_NEURONS
                ),
            ));
        }
        let mut neurons = Vec::with_capacity(self.neurons.len());
        for (i, raw) in self.neurons.into_iter().enumerate() {
            let should_be_input = i < self.inputs;
            if should_be_input != (raw.kind == Kind::Input) {
                return Err(invalid(
                    format!("neurons[{i}].kind"),
                    if should_be_input {
                        format!(
                            "the first {} neurons are the inputs and must be \"input\", found \"{}\"",
                            self.inputs, raw.kind
                        )
                    } else {
                        format!(
                            "only the first {} neurons (the inputs) may be \"input\"",
                            self.inputs
                        )
                    },
                ));
            }
            let delay = match (raw.kind, raw.delay) {
                (Kind::Input, None) => 0,
                (Kind::Input, Some(_)) => {
                    return Err(invalid(
                        format!("neurons[{i}].delay"),
                        "input neurons carry no delay",
                    ));
                }
                (_, None) => {
                    return Err(invalid(
                        format!("neurons[{i}].delay"),
                        format!(
                            "missing: a \"{}\" neuron needs a delay in 1..={max_delay}",
                            raw.kind
                        ),
                    ));
                }
                (_, Some(d)) => u8::try_from(d)
                    .ok()
                    .filter(|d| (1..=max_delay).contains(d))
                    .ok_or_else(|| {
                        invalid(
                            format!("neurons[{i}].delay"),
                            format!("must be within 1..={max_delay} (max_delay), found {d}"),
                        )
                    })?,
            };
            neurons.push(Neuron::new(raw.kind, delay));
        }
        let genome = Genome::new(self.inputs, max_delay, neurons, self.outputs, self.weights)?;
        Ok(GenomeDocument {
            genome,
            meta: self.meta,
        })
    }
}

/// Writes `genome` (and `meta`, if any) as an `evoctf-genome/1` document.
pub fn to_json(genome: &Genome, meta: Option<&Meta>) -> String {
    // Serialising plain data with finite floats cannot fail.
    serde_json::to_string(&out_document(genome, meta))
        .unwrap_or_else(|e| unreachable!("genome JSON: {e}"))
}

/// Writes `genome`'s `evoctf-genome/1` document without metadata to
/// `out` as it is serialised: the bytes of [`Genome::to_json`], without the
/// whole document in memory at once (a genome's id hashes them).
#[cfg(feature = "std")]
pub fn write_json<W: std::io::Write>(genome: &Genome, out: W) -> std::io::Result<()> {
    serde_json::to_writer(out, &out_document(genome, None)).map_err(std::io::Error::other)
}

fn out_document<'a>(genome: &'a Genome, meta: Option<&'a Meta>) -> OutDocument<'a> {
    OutDocument {
        format: FORMAT,
        inputs: genome.inputs(),
        max_delay: genome.max_delay(),
        neurons: genome
            .neurons()
            .iter()
            .map(|n| RawNeuron {
                kind: n.kind,
                delay: (n.kind != Kind::Input).then_some(u64::from(n.delay)),
            })
            .collect(),
        outputs: genome.outputs(),
        weights: DenseRows(genome),
        meta,
    }
}

impl Genome {
    /// Reads an `evoctf-genome/1` document, dropping its metadata.
    pub fn from_json(text: &str) -> Result<Genome, GenomeError> {
        GenomeDocument::from_json(text).map(|d| d.genome)
    }

    /// Writes this genome as an `evoctf-genome/1` document without metadata.
    pub fn to_json(&self) -> String {
        to_json(self, None)
    }
}
