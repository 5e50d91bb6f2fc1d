//! Disc obstacles: clearance and centre distance, the nearest of several, and validation.

use cohort_plant::obstacle::{nearest, nearest_centre, resolve_all, Obstacle, ObstacleSpec};
use nalgebra::Vector2;

fn disc(x: f64, y: f64, r: f64) -> Obstacle {
    Obstacle::new(Vector2::new(x, y), r).unwrap()
}

#[test]
fn clearance_and_centre_distance() {
    // S2's obstacle, as a point with the scenario's radii applied by the criteria.
    let o = disc(5.0, 10.0, 0.0);
    let p = Vector2::new(8.0, 14.0);
    assert_eq!(o.centre_distance(p), 5.0);
    assert_eq!(o.clearance(p, 0.0), 5.0);
    let o = disc(5.0, 10.0, 1.5);
    assert_eq!(o.centre_distance(p), 5.0, "the centre distance ignores the radii");
    assert_eq!(o.clearance(p, 0.25), 5.0 - 1.5 - 0.25);
    assert_eq!(o.clearance(Vector2::new(5.0, 11.0), 0.25), 1.0 - 1.75, "overlap is negative");
    assert_eq!(o.clearance(o.centre(), 0.0), -1.5);
}

#[test]
fn nearest_of_several() {
    let obstacles = [disc(0.0, 0.0, 1.0), disc(10.0, 0.0, 4.0), disc(0.0, 6.0, 0.5), disc(-3.0, -4.0, 0.0)];
    let p = Vector2::new(5.0, 0.0);
    // Clearances 5 − 1 − 0.1 = 3.9, 5 − 4 − 0.1 = 0.9, √61 − 0.6 ≈ 7.21, √80 − 0.1 ≈ 8.84.
    let n = nearest(&obstacles, p, 0.1).unwrap();
    assert_eq!(n.index, 1);
    assert!((n.distance - 0.9).abs() < 1e-12);
    // By centre distance discs 0 and 1 tie at 5; the tie goes to the lower index.
    let c = nearest_centre(&obstacles, p).unwrap();
    assert_eq!((c.index, c.distance), (0, 5.0));
    let c = nearest_centre(&obstacles, Vector2::new(0.0, 4.0)).unwrap();
    assert_eq!((c.index, c.distance), (2, 2.0));
    // The minimum is over every entry, not just the first ones.
    let n = nearest(&obstacles, Vector2::new(-3.0, -3.5), 0.0).unwrap();
    assert_eq!(n.index, 3);
    assert!((n.distance - 0.5).abs() < 1e-15);
    assert!(nearest(&[], p, 0.0).is_none() && nearest_centre(&[], p).is_none());
}

#[test]
fn validation_names_the_field() {
    let bad = |x: f64, y: f64, r: f64| Obstacle::new(Vector2::new(x, y), r).unwrap_err().field;
    assert_eq!(bad(f64::NAN, 0.0, 1.0), "centre[0]");
    assert_eq!(bad(0.0, f64::INFINITY, 1.0), "centre[1]");
    assert_eq!(bad(0.0, 0.0, -0.1), "radius");
    assert_eq!(bad(0.0, 0.0, f64::NAN), "radius");
    assert!(Obstacle::new(Vector2::zeros(), 0.0).is_ok());

    #[derive(serde::Deserialize)]
    struct File {
        obstacles: Vec<ObstacleSpec>,
    }
    let f: File = toml::from_str("[[obstacles]]\ncentre = [5.0, 10.0]\n[[obstacles]]\ncentre = [1.0, 2.0]\nradius = 0.3").unwrap();
    let all = resolve_all(&f.obstacles).unwrap();
    assert_eq!(all, vec![disc(5.0, 10.0, 0.0), disc(1.0, 2.0, 0.3)]);
    let f: File = toml::from_str("[[obstacles]]\ncentre = [5.0, 10.0]\n[[obstacles]]\ncentre = [1.0, 2.0]\nradius = -1.0").unwrap();
    assert_eq!(resolve_all(&f.obstacles).unwrap_err().field, "obstacles[1].radius");
    assert!(toml::from_str::<File>("[[obstacles]]\ncentre = [0.0, 0.0]\nradios = 1.0").is_err(), "unknown key");
}
