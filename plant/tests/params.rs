//! Parameters from configuration: defaults from docs/model.md, overrides, and errors that name
//! the field.

use cohort_plant::params::{ArmParamsSpec, WmmParamsSpec};
use cohort_plant::WmmParams;

fn resolve(toml_text: &str) -> Result<WmmParams, String> {
    let spec: WmmParamsSpec = toml::from_str(toml_text).map_err(|e| e.to_string())?;
    spec.resolve().map_err(|e| e.to_string())
}

#[test]
fn empty_configuration_is_the_model_md_robot() {
    let p = resolve("").unwrap();
    assert_eq!(p, WmmParams::default());
    assert_eq!((p.m_w, p.m_b, p.r, p.d, p.l_a, p.b, p.i_wd), (0.159, 17.25, 0.0508, 0.116, 0.100, 0.20, 1.0e-4));
    assert_eq!((p.links.l_1, p.links.l_2, p.links.l_c1, p.links.l_c2), (0.514, 0.362, 0.257, 0.181));
}

#[test]
fn overrides_apply_and_cm_offsets_follow_link_lengths() {
    let p = resolve("m_b = 20.0\nl_1 = 0.6\nfriction = [0.1, 0.1, 0.0, 0.0]").unwrap();
    assert_eq!(p.m_b, 20.0);
    assert_eq!(p.links.l_c1, 0.3);
    assert_eq!(p.links.l_c2, 0.181);
    assert_eq!(p.friction, [0.1, 0.1, 0.0, 0.0]);
    let p = resolve("l_1 = 0.6\nl_c1 = 0.2").unwrap();
    assert_eq!(p.links.l_c1, 0.2);
}

#[test]
fn bad_values_name_their_field() {
    for (text, field) in [
        ("m_b = -1.0", "`m_b`"),
        ("r = 0.0", "`r`"),
        ("i_2 = nan", "`i_2`"),
        ("l_2 = inf", "`l_2`"),
        ("friction = [0.0, 0.0, -0.5, 0.0]", "`friction[2]`"),
        ("b = 0.0", "`b`"),
    ] {
        let e = resolve(text).unwrap_err();
        assert!(e.contains(field), "{text:?} gave {e:?}, expected it to name {field}");
    }
}

#[test]
fn unknown_keys_and_wrong_types_are_rejected() {
    let e = resolve("m_bb = 3.0").unwrap_err();
    assert!(e.contains("m_bb"), "{e}");
    let e = resolve("r = \"big\"").unwrap_err();
    assert!(e.contains('r') && e.contains("line 1"), "{e}");
}

#[test]
fn arm_parameters_validate_too() {
    let spec: ArmParamsSpec = toml::from_str("m_2 = 0.0").unwrap();
    assert!(spec.resolve().unwrap_err().to_string().contains("`m_2`"));
    let spec: ArmParamsSpec = toml::from_str("").unwrap();
    assert_eq!(spec.resolve().unwrap().links, cohort_plant::LinkParams::default());
}
