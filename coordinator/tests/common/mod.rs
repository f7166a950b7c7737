//! What the API's tests share: the operations of the OpenAPI document.

use serde_json::Value;

/// Every operation of the document, its path's parameters filled in (an id
/// 1, a name, a genome id) and its required query parameters given.
#[allow(dead_code)] // (not every test crate that shares this walks it so)
pub fn operations(doc: &Value) -> Vec<(String, String)> {
    operations_with(doc, &"0".repeat(64))
}

/// [`operations`], with `genome` for a genome's id.
pub fn operations_with(doc: &Value, genome: &str) -> Vec<(String, String)> {
    let mut all = Vec::new();
    for (path, ops) in doc["paths"].as_object().unwrap() {
        for (method, op) in ops.as_object().unwrap() {
            let mut uri = path
                .replace("{id}", "1")
                .replace("{name}", "someone")
                .replace("{hash}", genome);
            let required: Vec<String> = op["parameters"]
                .as_array()
                .into_iter()
                .flatten()
                .filter(|p| p["in"] == "query" && p["required"] == true)
                .map(|p| format!("{}=0", p["name"].as_str().unwrap()))
                .collect();
            if !required.is_empty() {
                uri = format!("{uri}?{}", required.join("&"));
            }
            all.push((method.to_uppercase(), uri));
        }
    }
    all
}
