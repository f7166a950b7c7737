//! The shared-token check, one for REST and gRPC: `Authorization: Bearer
//! TOKEN`, compared in constant time.

/// Whether an `authorization` header value carries `token`.
pub fn bearer_carries(header: Option<&str>, token: &str) -> bool {
    header
        .and_then(|v| v.strip_prefix("Bearer "))
        .is_some_and(|given| constant_time_eq(given.as_bytes(), token.as_bytes()))
}

/// Whether two secrets are equal, compared in constant time.
pub fn same(a: &str, b: &str) -> bool {
    constant_time_eq(a.as_bytes(), b.as_bytes())
}

/// Compares two byte strings in a time that depends on their lengths only,
/// not on where they first differ (a token must not leak a byte at a time).
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_right_bearer_passes() {
        assert!(bearer_carries(Some("Bearer s3cret"), "s3cret"));
        for wrong in [
            None,
            Some("s3cret"),
            Some("Bearer s3cre"),
            Some("Bearer s3cret "),
            Some("Bearer S3cret"),
            Some("bearer s3cret"),
            Some("Bearer "),
        ] {
            assert!(!bearer_carries(wrong, "s3cret"), "{wrong:?}");
        }
    }
}
