//! A world as written in a run configuration is read strictly.

use arena::WorldSpec;

#[test]
fn a_world_spec_with_an_unknown_field_is_refused() {
    let ok: WorldSpec = serde_json::from_str(r#"{"random": 7}"#).unwrap();
    assert_eq!(ok, WorldSpec::Random { random: 7 });
    assert_eq!(
        serde_json::from_str::<WorldSpec>(r#""fig6""#).unwrap(),
        WorldSpec::Named("fig6".into())
    );
    assert!(serde_json::from_str::<WorldSpec>(r#"{"random": 7, "size": 3}"#).is_err());
    assert!(serde_json::from_str::<WorldSpec>(r#"{"seed": 7}"#).is_err());
}
