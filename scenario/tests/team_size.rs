//! Team sizes the runtime cannot represent are refused at load, naming the bound: never
//! folded onto another agent's bit or silently left out of the avoidance.

use cohort_scenario::{Scenario, MAX_AGENTS};

fn unicycles(n: usize, law: &str) -> String {
    let mut s = String::from("id = \"T\"\ntitle = \"team\"\nduration = 0.01\n[plant]\nkind = \"unicycles\"\n");
    for i in 0..n {
        s.push_str(&format!(
            "[[agents]]\n[agents.robot]\npose = [{}, 0.0, 0.0]\nv_max = 2.0\nomega_max = 3.0\n[agents.controller]\n{law}\n",
            3.0 * i as f64
        ));
    }
    s
}

const HOLD: &str = "kind = \"unicycle_tracking\"\nreference = { x = { offset = 1.0 } }\nlaw = { k = 20.0, k_theta = 10.0 }";

#[test]
fn more_agents_than_the_tick_can_name_are_refused() {
    assert_eq!(MAX_AGENTS, 64);
    let e = Scenario::parse(&unicycles(MAX_AGENTS + 1, HOLD), "big.toml").unwrap_err();
    assert_eq!(e.field.as_deref(), Some("agents"));
    assert!(e.message.contains("65 agents") && e.message.contains("at most 64"), "{e}");
}

#[test]
fn mobile_laws_refuse_more_neighbours_than_they_can_avoid() {
    assert!(Scenario::parse(&unicycles(17, HOLD), "ok.toml").is_ok());
    let e = Scenario::parse(&unicycles(18, HOLD), "crowd.toml").unwrap_err();
    assert!(e.to_string().contains("at most 16 neighbours") && e.to_string().contains("18 agents"), "{e}");
    assert!(e.line.is_some(), "points into the file: {e}");
}
