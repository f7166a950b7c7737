//! The genome JSON format `evoctf-genome/1`: good documents read back
//! exactly, and every malformed one is rejected with the field and the reason.

use neural::{Genome, GenomeDocument, GenomeError, Kind, Meta, Neuron};

const GOOD: &str = r#"{
  "format": "evoctf-genome/1",
  "inputs": 2,
  "max_delay": 3,
  "neurons": [{"kind": "input"}, {"kind": "input"},
              {"kind": "sigmoid", "delay": 1}, {"kind": "linear", "delay": 2}],
  "outputs": [2, 3],
  "weights": [[0.5, 0.0, 0.0, -1.25, 0.0],
              [0.0, 2.0, 1.0, 0.0, 0.125]],
  "meta": {"id": "g1", "run": "r1", "generation": 41, "fitness": 3.0}
}"#;

#[test]
fn reads_the_spec_example_shape() {
    let doc = GenomeDocument::from_json(GOOD).unwrap();
    let g = &doc.genome;
    assert_eq!(g.inputs(), 2);
    assert_eq!(g.max_delay(), 3);
    assert_eq!(g.neurons()[2], Neuron::new(Kind::Sigmoid, 1));
    assert_eq!(g.neurons()[3], Neuron::new(Kind::Linear, 2));
    assert_eq!(g.outputs(), &[2, 3]);
    assert_eq!(g.weight(2, 3), Some(-1.25));
    assert_eq!(g.weight(3, 4), Some(0.125));
    assert_eq!(g.connection_count(), 5);
    assert_eq!(
        doc.meta,
        Some(Meta {
            id: Some("g1".into()),
            run: Some("r1".into()),
            generation: Some(41),
            fitness: Some(3.0),
            engine: None,
        })
    );
    // Round trip, metadata included.
    let again = GenomeDocument::from_json(&doc.to_json()).unwrap();
    assert_eq!(again, doc);
}

#[test]
fn writes_inputs_without_delay() {
    let g = Genome::from_json(GOOD).unwrap();
    let text = g.to_json();
    assert!(text.starts_with(r#"{"format":"evoctf-genome/1","inputs":2,"max_delay":3,"neurons":[{"kind":"input"},{"kind":"input"},{"kind":"sigmoid","delay":1}"#), "{text}");
    assert!(!text.contains("meta"));
}

#[test]
fn weights_round_trip_bit_for_bit() {
    let tricky = [
        0.1,
        1.0 / 3.0,
        -2.5e-300,
        999_999.999_999_9,
        f64::MIN_POSITIVE,
        // (−0.0 is no connection: a_negative_zero_weight_is_no_connection.)
    ];
    let mut g = Genome::unconnected(1, 1, &[Neuron::new(Kind::Linear, 1)], vec![1]).unwrap();
    for (i, w) in tricky.iter().enumerate() {
        g.set_weight(1, i % 3, *w).unwrap();
        let back = Genome::from_json(&g.to_json()).unwrap();
        assert_eq!(back.weight(1, i % 3).unwrap().to_bits(), w.to_bits());
    }
}

/// Replaces `from` by `to` in the good document and expects an error whose
/// message contains every one of `want`.
fn rejects(from: &str, to: &str, want: &[&str]) {
    assert!(
        GOOD.contains(from),
        "bad test: {from:?} is not in the document"
    );
    let text = GOOD.replacen(from, to, 1);
    match Genome::from_json(&text) {
        Ok(_) => panic!("accepted a document with {to:?} for {from:?}"),
        Err(e) => {
            let msg = e.to_string();
            for w in want {
                assert!(msg.contains(w), "error {msg:?} should mention {w:?}");
            }
        }
    }
}

#[test]
fn malformed_documents_name_the_field_and_reason() {
    rejects(
        r#""evoctf-genome/1""#,
        r#""evoctf-genome/2""#,
        &["format", "evoctf-genome/1"],
    );
    rejects(r#""inputs": 2"#, r#""inputs": 0"#, &["inputs", "1..="]);
    rejects(r#""inputs": 2"#, r#""inputs": -1"#, &["inputs"]);
    rejects(
        r#""inputs": 2"#,
        r#""inputs": 3"#,
        &["neurons[2].kind", "input"],
    );
    rejects(r#""max_delay": 3"#, r#""max_delay": 0"#, &["max_delay"]);
    rejects(
        r#""max_delay": 3"#,
        r#""max_delay": 300"#,
        &["max_delay", "300"],
    );
    rejects(
        r#""delay": 2"#,
        r#""delay": 4"#,
        &["neurons[3].delay", "1..=3", "4"],
    );
    rejects(r#""delay": 1"#, r#""delay": 0"#, &["neurons[2].delay"]);
    rejects(
        r#"{"kind": "sigmoid", "delay": 1}"#,
        r#"{"kind": "sigmoid"}"#,
        &["neurons[2].delay", "missing"],
    );
    rejects(
        r#"{"kind": "input"}, {"kind": "input"}"#,
        r#"{"kind": "input", "delay": 1}, {"kind": "input"}"#,
        &["neurons[0].delay", "no delay"],
    );
    rejects(
        r#""kind": "sigmoid""#,
        r#""kind": "relu""#,
        &["neurons[2].kind", "relu"],
    );
    rejects(
        r#""kind": "linear""#,
        r#""kind": "input""#,
        &["neurons[3].kind"],
    );
    rejects(
        r#""outputs": [2, 3]"#,
        r#""outputs": [1, 3]"#,
        &["outputs[0]", "input"],
    );
    rejects(
        r#""outputs": [2, 3]"#,
        r#""outputs": [2, 4]"#,
        &["outputs[1]", "does not exist"],
    );
    rejects(
        r#""outputs": [2, 3]"#,
        r#""outputs": [3, 3]"#,
        &["outputs[1]", "already"],
    );
    rejects(r#""outputs": [2, 3]"#, r#""outputs": []"#, &["outputs"]);
    rejects(
        r#"[0.5, 0.0, 0.0, -1.25, 0.0]"#,
        r#"[0.5, 0.0, 0.0, -1.25]"#,
        &["weights[0]", "expected 5", "found 4"],
    );
    rejects(
        r#",
              [0.0, 2.0, 1.0, 0.0, 0.125]"#,
        "",
        &["weights", "expected 2 rows", "found 1"],
    );
    rejects("0.125", "NaN", &["weights"]);
    rejects("0.125", "1e400", &["weights[1][4]"]);
    rejects("0.125", "2e6", &["weights[1][4]", "limit"]);
    rejects("0.125", "\"x\"", &["weights[1][4]", "invalid type"]);
    rejects(
        r#""fitness": 3.0"#,
        r#""fitness": 3.0, "colour": "red""#,
        &["meta", "unknown field `colour`"],
    );
    rejects(
        r#""inputs": 2,"#,
        r#""inputs": 2, "extra": 1,"#,
        &["unknown field `extra`"],
    );
    rejects(r#""inputs": 2,"#, "", &["missing field `inputs`"]);
    rejects("}\n}", "}\n} trailing", &["trailing"]);
    rejects("{\n  \"format\"", "[\n  \"format\"", &["genome"]);
}

#[test]
fn oversized_documents_are_rejected_before_parsing() {
    let huge = " ".repeat(neural::json::MAX_DOCUMENT_BYTES + 1);
    assert!(matches!(
        Genome::from_json(&huge),
        Err(GenomeError::TooLarge { .. })
    ));
    // A genome over the neuron limit is rejected by count.
    let n = neural::MAX_NEURONS + 1;
    let mut neurons = vec![r#"{"kind":"input"}"#.to_string(); 2];
    neurons.extend((2..n).map(|_| r#"{"kind":"linear","delay":1}"#.to_string()));
    let text = format!(
        r#"{{"format":"evoctf-genome/1","inputs":2,"max_delay":1,"neurons":[{}],"outputs":[2],"weights":[]}}"#,
        neurons.join(",")
    );
    let err = Genome::from_json(&text).unwrap_err().to_string();
    assert!(err.contains("neurons") && err.contains("limit"), "{err}");
}

#[test]
fn meta_is_optional() {
    let text = GOOD.replacen(
        r#",
  "meta": {"id": "g1", "run": "r1", "generation": 41, "fitness": 3.0}"#,
        "",
        1,
    );
    let doc = GenomeDocument::from_json(&text).unwrap();
    assert_eq!(doc.meta, None);
    assert_eq!(doc.genome, Genome::from_json(GOOD).unwrap());
}

/// A −0.0 weight in a document is no connection, as 0.0 is: it is not
/// held, and the genome writes and compares as the one with 0.0 there
/// (the wire and the store never carried a −0.0, so a genome holding one
/// read back as another).
#[test]
fn a_negative_zero_weight_is_no_connection() {
    let doc = |w: &str| {
        format!(
            r#"{{"format":"evoctf-genome/1","inputs":2,"max_delay":1,
               "neurons":[{{"kind":"input"}},{{"kind":"input"}},{{"kind":"linear","delay":1}}],
               "outputs":[2],"weights":[[{w},0.5,0.0,{w}]]}}"#
        )
    };
    let negative = Genome::from_json(&doc("-0.0")).unwrap();
    let positive = Genome::from_json(&doc("0.0")).unwrap();
    assert_eq!(negative, positive);
    assert_eq!(negative.connection_count(), 1);
    assert_eq!(negative.row(2).unwrap(), &[(1, 0.5)]);
    assert_eq!(negative.to_json(), positive.to_json());
    assert!(!negative.to_json().contains("-0"), "{}", negative.to_json());
}
