//! Grading curves and bands: the behaviours that mutation testing (docs/testing.md) found
//! untested — the curve's sieves and the band's limits as read back, membership that can say no, limits that are
//! allowed to meet, and a curve with a plateau (a sieve interval holding no mass).

use ballast_geom::{GradingBand, GradingCurve, GradingError};

#[test]
fn a_band_reads_back_its_limits() {
    let band = GradingBand::try_new(
        vec![0.01, 0.02, 0.04],
        vec![0.0, 20.0, 100.0],
        vec![10.0, 60.0, 100.0],
    )
    .unwrap();
    assert_eq!(band.sizes(), &[0.01, 0.02, 0.04]);
    assert_eq!(band.lower(), &[0.0, 20.0, 100.0]);
    assert_eq!(band.upper(), &[10.0, 60.0, 100.0]);
    let arema = GradingBand::arema_no4();
    assert_eq!(arema.lower(), &[0.0, 0.0, 20.0, 90.0, 100.0]);
    assert_eq!(arema.upper(), &[5.0, 15.0, 55.0, 100.0, 100.0]);
}

#[test]
fn a_band_contains_only_lists_inside_it_at_every_sieve() {
    let band = GradingBand::arema_no4();
    assert!(band.contains(&[2.5, 7.5, 37.5, 95.0, 100.0]));
    // One sieve outside, at either limit; and a list of the wrong length.
    assert!(!band.contains(&[2.5, 7.5, 37.5, 80.0, 100.0]));
    assert!(!band.contains(&[6.0, 7.5, 37.5, 95.0, 100.0]));
    assert!(!band.contains(&[2.5, 7.5, 37.5, 95.0]));
}

#[test]
fn band_limits_may_meet_at_a_sieve() {
    // Lower equal to upper is a band of zero width there (AREMA's largest sieve is 100-100 %),
    // not crossed limits.
    let band = GradingBand::try_new(vec![0.01, 0.02], vec![30.0, 100.0], vec![30.0, 100.0]).unwrap();
    assert!(band.contains(&[30.0, 100.0]));
    assert!(matches!(
        GradingBand::try_new(vec![0.01, 0.02], vec![31.0, 100.0], vec![30.0, 100.0]),
        Err(GradingError::BandLimitsCrossed { index: 0, .. })
    ));
}

#[test]
fn a_curve_reads_back_its_sieves() {
    let curve = GradingCurve::try_from_mm(&[10.0, 20.0, 40.0], &[5.0, 30.0, 100.0]).unwrap();
    assert_eq!(curve.sizes(), &[0.01, 0.02, 0.04]);
    assert_eq!(curve.percent_passing(), &[5.0, 30.0, 100.0]);
    assert_eq!(curve.maximum_size(), 0.04);
}

#[test]
fn a_plateau_of_the_curve_passes_its_percentage_across_the_empty_interval() {
    // 30 % at 10 and 20 mm: the interval between holds no mass, so every opening in it passes
    // exactly 30 % (the mass below 10 mm, in the pan).
    let curve = GradingCurve::try_from_mm(&[10.0, 20.0, 40.0], &[30.0, 30.0, 100.0]).unwrap();
    for size in [0.0101, 0.015, 0.0199, 0.02] {
        let passing = curve.percent_passing_at(size);
        assert!((passing - 30.0).abs() < 1e-9, "at {size} m: {passing}");
    }
    assert!((curve.percent_passing_at(0.04) - 100.0).abs() < 1e-9);
}
