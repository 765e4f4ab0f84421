//! Stone generator against its specification: grading of a large sample inside the AREMA No. 4
//! band, determinism, validity and shape ranges of every stone, convex and non-convex modes, and
//! the typed errors of bad inputs.

use ballast_geom::{
    GradingBand, GradingCurve, GradingError, Polygon, ShapeError, ShapeParams, Stone, StoneGenerator,
    elongation, min_feret_width, sieve_analysis, sieve_analysis_of,
};

/// Relative slack on measured shape quantities (they are set by construction, up to round-off).
const ROUND_OFF: f64 = 1e-9;

fn arema_generator(shape: ShapeParams) -> StoneGenerator {
    let curve = GradingBand::arema_no4()
        .midpoint_curve()
        .expect("AREMA No. 4 mid-points form a curve");
    StoneGenerator::new(curve, shape)
}

#[test]
fn sample_of_2000_stones_lies_in_the_arema_no4_band() {
    let band = GradingBand::arema_no4();
    for convex in [true, false] {
        let shape = ShapeParams::try_new(5..=10, 1.0..=2.0, 0.5, convex).unwrap();
        let stones = arema_generator(shape).generate_sample(2000, 20240611);
        // Sieve by the measured minimum Feret width, not the stored size, and weigh by area.
        let sizes: Vec<f64> = stones.iter().map(|s| min_feret_width(s.polygon())).collect();
        let masses: Vec<f64> = stones.iter().map(Stone::area).collect();
        let passing = sieve_analysis(&sizes, &masses, band.sizes()).unwrap();
        let by_stored = sieve_analysis_of(&stones, band.sizes()).unwrap();
        for (measured, stored) in passing.iter().zip(&by_stored) {
            assert!((measured - stored).abs() < 1e-9, "{measured} vs {stored}");
        }
        println!(
            "convex = {convex}: percent passing {passing:?} at {:?} m",
            band.sizes()
        );
        let violations = band.violations(&passing);
        assert!(
            violations.is_empty(),
            "convex = {convex}: percent passing {passing:?} leaves the band at sieves \
             {violations:?} (lower {:?}, upper {:?})",
            band.lower(),
            band.upper()
        );
        // Closer than the band: within 3 percentage points of the curve at every sieve
        // (sampling noise at 2000 stones is about 1 point at the coarse end).
        let curve = GradingCurve::arema_no4_midpoints();
        for (s, p) in band.sizes().iter().zip(&passing) {
            let target = curve.percent_passing_at(*s);
            assert!((p - target).abs() < 3.0, "sieve {s}: {p} % vs {target} %");
        }
    }
}

#[test]
fn same_seed_same_sample_other_seed_other_sample() {
    let generator = arema_generator(ShapeParams::default());
    let a = generator.generate_sample(200, 42);
    let b = generator.generate_sample(200, 42);
    let c = generator.generate_sample(200, 43);
    assert_eq!(a, b);
    assert_ne!(a, c);
    // Not just one stone: most differ.
    let differing = a.iter().zip(&c).filter(|(x, y)| x != y).count();
    assert!(differing > 190, "{differing}");
}

#[test]
fn every_stone_is_valid_and_within_its_shape_ranges() {
    for convex in [true, false] {
        let shape = ShapeParams::try_new(5..=10, 1.0..=2.0, 0.8, convex).unwrap();
        let generator = arema_generator(shape);
        let curve = generator.grading().clone();
        for stone in generator.generate_sample(1000, 9) {
            let p = stone.polygon();
            // Re-validating the vertex list must succeed and give back the same polygon.
            let revalidated = Polygon::try_new(p.vertices().to_vec()).expect("valid polygon");
            assert_eq!(revalidated.vertices(), p.vertices());
            assert!((5..=10).contains(&p.len()), "{} vertices", p.len());
            let e = elongation(p);
            assert!((1.0 - ROUND_OFF..=2.0 + ROUND_OFF).contains(&e), "elongation {e}");
            let w = min_feret_width(p);
            assert!((w - stone.sieve_size()).abs() <= ROUND_OFF * w);
            assert!(
                (curve.minimum_size() * (1.0 - ROUND_OFF)..=curve.maximum_size() * (1.0 + ROUND_OFF))
                    .contains(&w),
                "size {w}"
            );
            assert!(p.centroid().length() <= ROUND_OFF * w);
            assert!(p.area() > 0.0);
        }
    }
}

#[test]
fn orientations_are_spread() {
    // The major axis of the inertia ellipse of elongated stones should point anywhere: count
    // stones per quarter turn of the axis angle (which is defined modulo pi).
    let shape = ShapeParams::try_new(6..=8, 1.8..=2.0, 0.3, true).unwrap();
    let stones = arema_generator(shape).generate_sample(800, 5);
    let mut bins = [0usize; 4];
    for s in &stones {
        let (_, _, axis) = ballast_geom::AreaTensor::of(s.polygon()).principal();
        let a = axis.rem_euclid(std::f64::consts::PI);
        bins[((a / std::f64::consts::FRAC_PI_4) as usize).min(3)] += 1;
    }
    for b in bins {
        assert!((140..=260).contains(&b), "{bins:?}");
    }
}

#[test]
fn convex_flag_controls_convexity() {
    let convex =
        arema_generator(ShapeParams::try_new(5..=10, 1.0..=2.0, 1.0, true).unwrap()).generate_sample(1000, 1);
    assert!(convex.iter().all(|s| s.polygon().is_convex()));
    let non_convex = arema_generator(ShapeParams::try_new(5..=10, 1.0..=2.0, 1.0, false).unwrap())
        .generate_sample(1000, 1);
    let reflex = non_convex.iter().filter(|s| !s.polygon().is_convex()).count();
    println!("{reflex} of 1000 non-convex stones have a reflex vertex");
    assert!(
        reflex >= 800,
        "only {reflex} of 1000 non-convex stones have a reflex vertex"
    );
}

#[test]
// Empty ranges are the point: they must be rejected.
#[allow(clippy::reversed_empty_ranges)]
fn bad_inputs_give_typed_errors() {
    assert!(matches!(
        GradingCurve::try_from_mm(&[9.5, 19.0, 19.0], &[0.0, 50.0, 100.0]),
        Err(GradingError::SizesNotIncreasing { index: 2, .. })
    ));
    assert!(matches!(
        GradingCurve::try_from_mm(&[9.5, 19.0, 25.4], &[0.0, 101.0, 100.0]),
        Err(GradingError::PercentOutOfRange { index: 1, .. })
    ));
    assert!(matches!(
        GradingCurve::try_from_mm(&[9.5, 19.0, 25.4], &[10.0, 5.0, 100.0]),
        Err(GradingError::PercentDecreasing { index: 1, .. })
    ));
    assert!(matches!(
        GradingCurve::try_from_mm(&[9.5, 19.0], &[10.0, 99.0]),
        Err(GradingError::LargestNotFull { index: 1, .. })
    ));
    assert!(matches!(
        GradingCurve::try_new(vec![0.0, 0.02], vec![0.0, 100.0]),
        Err(GradingError::InvalidSize { index: 0, .. })
    ));
    assert_eq!(
        ShapeParams::try_new(4..=3, 1.0..=2.0, 0.5, true),
        Err(ShapeError::EmptyVertexRange { min: 4, max: 3 })
    );
    assert!(matches!(
        ShapeParams::try_new(5..=10, 1.0..=2.0, -0.1, true),
        Err(ShapeError::InvalidIrregularity { .. })
    ));
    assert!(matches!(
        ShapeParams::try_new(5..=10, 0.5..=2.0, 0.5, false),
        Err(ShapeError::InvalidElongation { .. })
    ));
    // The error message names the sieve.
    let message = GradingCurve::try_from_mm(&[9.5, 19.0, 25.4], &[10.0, 5.0, 100.0])
        .unwrap_err()
        .to_string();
    assert!(message.contains("sieve 1"), "{message}");
}
