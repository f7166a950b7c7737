//! Worker credentials: stored by the hash of their token, every change
//! counted, a pool's members numbered.

use store::Store;

#[tokio::test]
async fn credentials_are_added_rotated_and_revoked_and_each_change_counted() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("c.db")).await.unwrap();
    assert_eq!(store.credentials_version().await.unwrap(), 0);
    assert!(
        store
            .add_credential("rack-1", false, &[1; 32])
            .await
            .unwrap()
    );
    assert!(store.add_credential("k8s", true, &[2; 32]).await.unwrap());
    // A name is one credential's: the second is refused, the first kept.
    assert!(
        !store
            .add_credential("rack-1", true, &[3; 32])
            .await
            .unwrap()
    );
    assert_eq!(store.credentials_version().await.unwrap(), 2);
    let all = store.credentials().await.unwrap();
    let names: Vec<(&str, bool, &[u8])> = all
        .iter()
        .map(|c| (c.name.as_str(), c.pool, c.token_hash.as_slice()))
        .collect();
    assert_eq!(
        names,
        [("k8s", true, &[2; 32][..]), ("rack-1", false, &[1; 32][..])]
    );
    // The token is never in what the API shows.
    let shown = serde_json::to_value(&all[0]).unwrap();
    assert!(shown.get("token_hash").is_none(), "{shown}");
    // A pool's members are numbered from 1; a lone worker's credential is
    // no pool.
    assert_eq!(store.next_pool_member("k8s").await.unwrap(), Some(1));
    assert_eq!(store.next_pool_member("k8s").await.unwrap(), Some(2));
    assert_eq!(store.next_pool_member("rack-1").await.unwrap(), None);
    assert!(store.rotate_credential("rack-1", &[4; 32]).await.unwrap());
    assert!(!store.rotate_credential("nobody", &[5; 32]).await.unwrap());
    let rotated = store.credentials().await.unwrap();
    assert_eq!(rotated[1].token_hash, vec![4; 32]);
    assert!(rotated[1].rotated_at.is_some());
    assert!(store.revoke_credential("rack-1").await.unwrap());
    assert!(!store.revoke_credential("rack-1").await.unwrap());
    assert_eq!(store.credentials().await.unwrap().len(), 1);
    assert_eq!(store.credentials_version().await.unwrap(), 4);
    // Two credentials cannot share a token.
    assert!(
        store
            .add_credential("other", false, &[2; 32])
            .await
            .is_err()
    );
}

/// Trust is kept only for an identity whose credential is current, and a
/// quarantine takes it away.
#[tokio::test]
async fn trust_needs_a_current_credential_and_goes_with_a_quarantine() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("t.db")).await.unwrap();
    store.trust_identity("nobody").await.unwrap();
    assert!(!store.identity_trusted("nobody").await.unwrap());
    assert!(store.add_credential("k8s", true, &[7; 32]).await.unwrap());
    store.trust_identity("k8s/2").await.unwrap();
    store.trust_identity("k8s-other/1").await.unwrap();
    assert!(store.identity_trusted("k8s/2").await.unwrap());
    assert!(!store.identity_trusted("k8s-other/1").await.unwrap());
    let w = ids::WorkerId::new("w1-abc");
    store.upsert_worker(&w, "k8s/2", 1, true).await.unwrap();
    store.quarantine_worker(&w, "it lied").await.unwrap();
    assert!(!store.identity_trusted("k8s/2").await.unwrap());
}

#[tokio::test]
async fn readers_are_added_and_revoked_by_name_and_each_change_counted() {
    let dir = tempfile::tempdir().unwrap();
    let store = Store::open(&dir.path().join("r.db")).await.unwrap();
    assert!(store.add_reader("lab", &[7; 32]).await.unwrap());
    assert!(
        !store.add_reader("lab", &[8; 32]).await.unwrap(),
        "one of a name"
    );
    assert!(store.add_reader("grafana", &[9; 32]).await.unwrap());
    // A reader's token cannot be another reader's.
    assert!(store.add_reader("copy", &[9; 32]).await.is_err());
    // Counted with the credentials' changes: a running coordinator polls
    // one number.
    assert_eq!(store.credentials_version().await.unwrap(), 2);
    let all = store.readers().await.unwrap();
    let names: Vec<(&str, &[u8])> = all
        .iter()
        .map(|r| (r.name.as_str(), r.token_hash.as_slice()))
        .collect();
    assert_eq!(names, [("grafana", &[9; 32][..]), ("lab", &[7; 32][..])]);
    let shown = serde_json::to_value(&all[0]).unwrap();
    assert!(shown.get("token_hash").is_none(), "{shown}");
    assert!(store.revoke_reader("lab").await.unwrap());
    assert!(!store.revoke_reader("lab").await.unwrap());
    assert_eq!(store.readers().await.unwrap().len(), 1);
    assert_eq!(store.credentials_version().await.unwrap(), 3);
}
