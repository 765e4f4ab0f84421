//! The far level against the brute-force box test over random motion sequences, and the circle
//! filter against exact overlap of convex polygons.

use ballast_contact::far_level::{BodyPair, SweepAndPrune, brute_force_pairs};
use ballast_contact::{CellParams, detect_pair};
use ballast_geom::{Aabb, BoundingCircle, Polygon, Pose, Vec2, convex_hull};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;

fn square(centre: Vec2, half: Vec2) -> Aabb {
    Aabb {
        min: centre - half,
        max: centre + half,
    }
}

/// Updates `far` with `boxes` and checks the heap against brute force; returns whether the
/// update rebuilt.
fn check_step(far: &mut SweepAndPrune, boxes: &[Aabb], label: &str) -> bool {
    let stats = far.update(boxes);
    let brute = brute_force_pairs(boxes);
    assert_eq!(far.pairs(), brute.as_slice(), "{label}: {stats:?}");
    assert!(
        far.pairs().windows(2).all(|w| w[0] < w[1]) && far.pairs().iter().all(|&(i, j)| i < j),
        "{label}: heap not strictly sorted with i < j"
    );
    stats.rebuilt
}

#[test]
fn random_small_moves_keep_the_heap_exact() {
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let n = 600;
    let mut centres: Vec<Vec2> = (0..n)
        .map(|_| Vec2::new(rng.random_range(0.0..12.0), rng.random_range(0.0..6.0)))
        .collect();
    let halves: Vec<Vec2> = (0..n)
        .map(|_| Vec2::new(rng.random_range(0.05..0.4), rng.random_range(0.05..0.4)))
        .collect();
    let mut far = SweepAndPrune::new();
    let mut total_swaps = 0;
    for step in 0..300 {
        for c in &mut centres {
            *c += Vec2::new(rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02));
        }
        let boxes: Vec<Aabb> = centres.iter().zip(&halves).map(|(&c, &h)| square(c, h)).collect();
        let rebuilt = check_step(&mut far, &boxes, &format!("step {step}"));
        assert_eq!(rebuilt, step == 0, "step {step}");
        if step > 0 {
            total_swaps += far.update(&boxes).swaps;
        }
    }
    // Re-submitting the same boxes costs no swap.
    assert_eq!(total_swaps, 0);
}

#[test]
fn large_jumps_of_a_few_bodies_stay_incremental_and_exact() {
    let mut rng = Pcg64Mcg::seed_from_u64(2);
    let n = 400;
    let mut centres: Vec<Vec2> = (0..n)
        .map(|_| Vec2::new(rng.random_range(0.0..10.0), rng.random_range(0.0..10.0)))
        .collect();
    let half = Vec2::splat(0.3);
    let mut far = SweepAndPrune::new();
    for step in 0..150 {
        for _ in 0..4 {
            let k = rng.random_range(0..n);
            centres[k] = Vec2::new(rng.random_range(0.0..10.0), rng.random_range(0.0..10.0));
        }
        let boxes: Vec<Aabb> = centres.iter().map(|&c| square(c, half)).collect();
        let rebuilt = check_step(&mut far, &boxes, &format!("step {step}"));
        assert_eq!(rebuilt, step == 0, "step {step}");
    }
}

#[test]
fn rows_crossing_each_other() {
    // Two rows of boxes sliding through each other in opposite directions, and a column
    // crossing both: every box passes every box of the other row.
    let n_row = 40;
    let mut far = SweepAndPrune::new();
    for step in 0..400 {
        let shift = step as f64 * 0.013;
        let mut boxes = Vec::new();
        for k in 0..n_row {
            let x = k as f64 * 0.5;
            boxes.push(square(Vec2::new(x + shift, 0.0), Vec2::new(0.2, 0.3)));
            boxes.push(square(Vec2::new(x - shift, 0.1), Vec2::new(0.2, 0.3)));
            boxes.push(square(
                Vec2::new(5.0, k as f64 * 0.3 - 6.0 + shift),
                Vec2::new(0.1, 0.1),
            ));
        }
        check_step(&mut far, &boxes, &format!("step {step}"));
    }
}

#[test]
fn identical_coordinates_and_touching_edges() {
    // Unit boxes at integer positions: many equal bounds, exact face and corner contact,
    // and boxes stacked exactly on top of each other.
    let mut rng = Pcg64Mcg::seed_from_u64(4);
    let n = 300;
    let mut cells: Vec<(i32, i32)> = (0..n)
        .map(|_| (rng.random_range(0..12), rng.random_range(0..12)))
        .collect();
    let mut far = SweepAndPrune::new();
    for step in 0..300 {
        for cell in &mut cells {
            if rng.random_bool(0.2) {
                cell.0 += rng.random_range(-1..=1);
                cell.1 += rng.random_range(-1..=1);
            }
        }
        // Every tenth step, pile a block of bodies onto one cell.
        if step % 10 == 5 {
            let target = cells[0];
            for cell in cells.iter_mut().take(30) {
                *cell = target;
            }
        }
        let boxes: Vec<Aabb> = cells
            .iter()
            .map(|&(x, y)| Aabb {
                min: Vec2::new(x as f64, y as f64),
                max: Vec2::new(x as f64 + 1.0, y as f64 + 1.0),
            })
            .collect();
        check_step(&mut far, &boxes, &format!("step {step}"));
    }
}

#[test]
fn body_count_changes_rebuild() {
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let mut far = SweepAndPrune::new();
    let mut changes = 0;
    for step in 0..40 {
        let previous = far.body_count();
        let n = rng.random_range(0..120);
        let boxes: Vec<Aabb> = (0..n)
            .map(|_| {
                square(
                    Vec2::new(rng.random_range(0.0..5.0), rng.random_range(0.0..5.0)),
                    Vec2::splat(0.3),
                )
            })
            .collect();
        let rebuilt = check_step(&mut far, &boxes, &format!("step {step}"));
        // A change of the body count must rebuild the lists (step 0 starts from none).
        if n != previous || step == 0 {
            assert!(rebuilt, "step {step}: {previous} -> {n} bodies without a rebuild");
            changes += 1;
        }
        assert_eq!(far.body_count(), n);
    }
    assert!(
        changes > 30,
        "the sequence must change the count often: {changes}"
    );
}

#[test]
fn the_same_sequence_gives_the_same_heaps() {
    let run = || -> Vec<Vec<BodyPair>> {
        let mut rng = Pcg64Mcg::seed_from_u64(6);
        let mut centres: Vec<Vec2> = (0..200)
            .map(|_| Vec2::new(rng.random_range(0.0..6.0), rng.random_range(0.0..6.0)))
            .collect();
        let mut far = SweepAndPrune::new();
        (0..50)
            .map(|_| {
                for c in &mut centres {
                    *c += Vec2::new(rng.random_range(-0.1..0.1), rng.random_range(-0.1..0.1));
                }
                let boxes: Vec<Aabb> = centres.iter().map(|&c| square(c, Vec2::splat(0.25))).collect();
                far.update(&boxes);
                far.pairs().to_vec()
            })
            .collect()
    };
    let first = run();
    assert!(first.iter().any(|heap| !heap.is_empty()));
    assert_eq!(first, run());
}

/// A random convex stone of about `radius` around the origin (body frame, centroid at 0).
fn random_convex(rng: &mut Pcg64Mcg, radius: f64) -> Polygon {
    loop {
        let count = rng.random_range(5..=10);
        let points: Vec<Vec2> = (0..count)
            .map(|_| {
                let angle = rng.random_range(0.0..std::f64::consts::TAU);
                Vec2::from_angle(angle) * radius * rng.random_range(0.5..1.0)
            })
            .collect();
        if let Ok(polygon) = Polygon::try_new(convex_hull(&points)) {
            return polygon.centered().0;
        }
    }
}

/// Whether two convex polygons (world vertices) share a point: no separating edge normal.
fn convex_overlap(a: &[Vec2], b: &[Vec2]) -> bool {
    let separated_by_edges_of = |p: &[Vec2], q: &[Vec2]| {
        (0..p.len()).any(|k| {
            let edge = p[(k + 1) % p.len()] - p[k];
            let axis = Vec2::new(edge.y, -edge.x);
            let project = |vs: &[Vec2]| {
                vs.iter()
                    .map(|v| v.dot(axis))
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), d| {
                        (lo.min(d), hi.max(d))
                    })
            };
            let ((p_lo, p_hi), (q_lo, q_hi)) = (project(p), project(q));
            p_hi < q_lo || q_hi < p_lo
        })
    };
    !separated_by_edges_of(a, b) && !separated_by_edges_of(b, a)
}

#[test]
fn circle_filter_is_exact_and_never_drops_overlapping_stones() {
    let mut rng = Pcg64Mcg::seed_from_u64(8);
    let side = 15;
    let radius = 0.02;
    let stones: Vec<Polygon> = (0..side * side)
        .map(|_| random_convex(&mut rng, radius))
        .collect();
    let mut poses: Vec<Pose> = (0..side * side)
        .map(|k| {
            let grid = Vec2::new((k % side) as f64, (k / side) as f64) * 0.034;
            Pose::new(
                grid + Vec2::new(rng.random_range(-0.003..0.003), rng.random_range(-0.003..0.003)),
                rng.random_range(0.0..std::f64::consts::TAU),
            )
        })
        .collect();
    let mut far = SweepAndPrune::new();
    let mut filtered = Vec::new();
    let mut contacts = Vec::new();
    let mut world = (Vec::new(), Vec::new());
    let (mut dropped, mut overlapping) = (0, 0);
    for step in 0..30 {
        for pose in &mut poses {
            pose.position += Vec2::new(rng.random_range(-0.001..0.001), rng.random_range(-0.001..0.001));
            *pose = Pose::new(pose.position, pose.angle() + rng.random_range(-0.05..0.05));
        }
        let boxes: Vec<Aabb> = stones.iter().zip(&poses).map(|(s, p)| s.aabb(p)).collect();
        let circles: Vec<BoundingCircle> = stones
            .iter()
            .zip(&poses)
            .map(|(s, p)| s.bounding_circle(p))
            .collect();
        check_step(&mut far, &boxes, &format!("step {step}"));
        filtered.clear();
        far.pairs_with_circle_filter(&circles, &mut filtered);
        let expected: Vec<BodyPair> = brute_force_pairs(&boxes)
            .into_iter()
            .filter(|&(i, j)| circles[i as usize].overlaps(&circles[j as usize]))
            .collect();
        assert_eq!(filtered, expected, "step {step}");
        dropped += far.pairs().len() - filtered.len();
        // Every pair of stones that really overlaps, or that the near level finds in contact,
        // survives the filter.
        for i in 0..stones.len() {
            stones[i].world_vertices_into(&poses[i], &mut world.0);
            for j in i + 1..stones.len() {
                stones[j].world_vertices_into(&poses[j], &mut world.1);
                contacts.clear();
                let counts = detect_pair(
                    &stones[i],
                    &poses[i],
                    &stones[j],
                    &poses[j],
                    CellParams::with_depth(0.004),
                    &mut contacts,
                );
                let overlap = convex_overlap(&world.0, &world.1);
                assert!(counts.contacts == 0 || overlap, "contact without overlap {i} {j}");
                if overlap {
                    overlapping += 1;
                    let pair = (i as u32, j as u32);
                    assert!(
                        filtered.binary_search(&pair).is_ok(),
                        "step {step}: overlapping stones {pair:?} filtered out"
                    );
                }
            }
        }
    }
    // The scenario must exercise both sides of the filter.
    assert!(dropped > 0 && overlapping > 0, "{dropped} {overlapping}");
}

proptest! {
    #[test]
    fn lattice_sequences_match_brute_force(
        steps in prop::collection::vec(
            prop::collection::vec((0i32..6, 0i32..6, 0i32..3, 0i32..3), 24),
            1..8,
        )
    ) {
        let mut far = SweepAndPrune::new();
        for step in &steps {
            let boxes: Vec<Aabb> = step
                .iter()
                .map(|&(x, y, w, h)| Aabb {
                    min: Vec2::new(x as f64, y as f64),
                    max: Vec2::new((x + w) as f64, (y + h) as f64),
                })
                .collect();
            far.update(&boxes);
            let brute = brute_force_pairs(&boxes);
            prop_assert_eq!(far.pairs(), brute.as_slice());
        }
    }
}
