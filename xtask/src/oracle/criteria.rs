//! The oracle's pass/fail criteria (module docs of `oracle`, criteria 1-4 and `--strict`),
//! apart from its printing: [`summarise`] reduces the pairs to counts and agreement shares,
//! [`judge`] turns a summary into the list of failed criteria. Both are pure, so the criteria
//! are unit-tested on made-up pairs.

use super::{Aim, Family, Outcome, PENETRATION_BINS, POSE_ATTEMPTS, REQUIRED_SHARE, SMALL_OVERLAP, percent};

/// One row of the overlap yes/no table: a family and an aim.
#[derive(Debug, Clone, PartialEq)]
pub struct OverlapRow {
    pub family: Family,
    pub aim: Aim,
    pub pairs: usize,
    pub parry_overlap: usize,
    pub parry_apart: usize,
    pub ours_overlap: usize,
    /// Overlaps missed with no vertex of either stone inside the other (crossing corners).
    pub missed_crossing: usize,
    /// Overlaps missed although a vertex is inside the other stone.
    pub missed_vertex: usize,
    /// Separated pairs reported overlapping.
    pub spurious: usize,
    pub deep_vertex_pairs: usize,
    pub reposed: usize,
}

/// The share of a population whose depth and normal agree with parry's, percent (NaN when the
/// population is empty).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Agreement {
    pub pairs: usize,
    pub depth: f64,
    pub normal: f64,
}

impl Agreement {
    fn of(population: &[&Outcome]) -> Self {
        let n = population.len();
        Self {
            pairs: n,
            depth: percent(population.iter().filter(|o| o.depth_ok()).count(), n),
            normal: percent(population.iter().filter(|o| o.normal_ok()).count(), n),
        }
    }

    /// Both shares at least [`REQUIRED_SHARE`] (false for an empty population).
    pub fn holds(&self) -> bool {
        let required = 100.0 * REQUIRED_SHARE;
        self.depth >= required && self.normal >= required
    }
}

/// What one family's overlapping pairs say.
#[derive(Debug, Clone, PartialEq)]
pub struct FamilySummary {
    pub family: Family,
    /// Pairs parry finds overlapping.
    pub overlapping: usize,
    /// Agreement over all of them (criterion 3 as first briefed, `--strict`).
    pub all: Agreement,
    /// Over those with parry penetration up to `SMALL_OVERLAP d` (criterion 4).
    pub small: Agreement,
    /// Over the vertex-edge situation: one stone's vertices, none deep (criterion 3).
    pub one_sided: Agreement,
    /// By bin of parry penetration over `d`: `(lo, hi, agreement)`.
    pub bins: Vec<(f64, f64, Agreement)>,
    /// Pairs where our deepest depth exceeds parry's beyond round-off (criterion 2).
    pub ours_deeper: usize,
}

/// Everything the criteria read.
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    pub overlap_rows: Vec<OverlapRow>,
    pub families: Vec<FamilySummary>,
}

impl Summary {
    fn total(&self, f: impl Fn(&OverlapRow) -> usize) -> usize {
        self.overlap_rows.iter().map(f).sum()
    }

    /// Overlaps missed with no vertex inside either stone, over all rows.
    pub fn crossing_misses(&self) -> usize {
        self.total(|r| r.missed_crossing)
    }
}

/// Reduces the pairs to the counts and shares the tables print and the criteria judge.
pub fn summarise(outcomes: &[Outcome]) -> Summary {
    let mut overlap_rows = Vec::new();
    for family in [Family::Convex, Family::NonConvex] {
        for aim in [Aim::Overlap, Aim::NearMiss] {
            let group: Vec<&Outcome> = outcomes
                .iter()
                .filter(|o| o.family == family && o.aim == aim)
                .collect();
            let count = |f: &dyn Fn(&Outcome) -> bool| group.iter().filter(|o| f(o)).count();
            overlap_rows.push(OverlapRow {
                family,
                aim,
                pairs: group.len(),
                parry_overlap: count(&|o| o.parry_overlaps()),
                parry_apart: count(&|o| o.parry_separated()),
                ours_overlap: count(&|o| o.ours_overlap()),
                missed_crossing: count(&|o| o.parry_overlaps() && !o.ours_overlap() && !o.vertex_inside),
                missed_vertex: count(&|o| o.parry_overlaps() && !o.ours_overlap() && o.vertex_inside),
                spurious: count(&|o| o.parry_separated() && o.ours_overlap()),
                deep_vertex_pairs: count(&|o| o.deep_vertices > 0),
                reposed: count(&|o| o.retries > 0),
            });
        }
    }
    let families = [Family::Convex, Family::NonConvex]
        .into_iter()
        .map(|family| {
            let overlapping: Vec<&Outcome> = outcomes
                .iter()
                .filter(|o| o.family == family && o.parry_overlaps())
                .collect();
            let select = |f: &dyn Fn(&Outcome) -> bool| -> Vec<&Outcome> {
                overlapping.iter().copied().filter(|o| f(o)).collect()
            };
            FamilySummary {
                family,
                overlapping: overlapping.len(),
                all: Agreement::of(&overlapping),
                small: Agreement::of(&select(&|o| o.parry_depth() <= SMALL_OVERLAP * o.cell_depth)),
                one_sided: Agreement::of(&select(&|o| o.one_sided())),
                bins: PENETRATION_BINS
                    .iter()
                    .map(|&(lo, hi)| {
                        let bin = select(&|o| (lo..hi).contains(&(o.parry_depth() / o.cell_depth)));
                        (lo, hi, Agreement::of(&bin))
                    })
                    .collect(),
                ours_deeper: overlapping.iter().filter(|o| o.ours_exceeds_parry()).count(),
            }
        })
        .collect();
    Summary {
        overlap_rows,
        families,
    }
}

/// The message for crossing-corner misses (judged with `--strict`, printed otherwise).
pub fn crossing_message(misses: usize) -> String {
    format!("{misses} overlaps with no vertex inside either stone (crossing corners) missed")
}

/// The criteria that fail, in a fixed order; empty when all hold. `failed_pairs` counts the
/// pairs the oracle itself could not place.
pub fn judge(summary: &Summary, failed_pairs: usize, strict: bool) -> Vec<String> {
    let mut failures = Vec::new();
    if failed_pairs > 0 {
        failures.push(format!(
            "{failed_pairs} pairs could not be placed in {POSE_ATTEMPTS} poses"
        ));
    }
    // Criterion 1.
    let spurious = summary.total(|r| r.spurious);
    if spurious > 0 {
        failures.push(format!("{spurious} separated pairs reported as overlapping"));
    }
    let vertex_misses = summary.total(|r| r.missed_vertex);
    if vertex_misses > 0 {
        failures.push(format!(
            "{vertex_misses} overlaps missed although a vertex is inside the other stone"
        ));
    }
    let crossing = summary.crossing_misses();
    if strict && crossing > 0 {
        failures.push(crossing_message(crossing));
    }
    // Criteria 2-4 hold for convex stones; non-convex figures are reported only.
    for family in summary.families.iter().filter(|f| f.family == Family::Convex) {
        let required = 100.0 * REQUIRED_SHARE;
        if family.overlapping == 0 {
            failures.push("no convex overlapping pair".to_string());
        }
        if family.ours_deeper > 0 {
            failures.push(format!(
                "our deepest depth exceeds the convex MTD on {} pairs",
                family.ours_deeper
            ));
        }
        let all = family.all;
        if strict && !all.holds() {
            failures.push(format!(
                "convex agreement over all overlapping pairs: depth {:.3} %, normal {:.3} % < {required:.0} %",
                all.depth, all.normal
            ));
        }
        let small = family.small;
        if !small.holds() {
            failures.push(format!(
                "convex agreement over small overlaps (<= {SMALL_OVERLAP} d): depth {:.3} %, normal \
                 {:.3} % < {required:.0} %",
                small.depth, small.normal
            ));
        }
        let one = family.one_sided;
        if !one.holds() {
            failures.push(format!(
                "convex vertex-edge agreement: depth {:.3} %, normal {:.3} % < {required:.0} %",
                one.depth, one.normal
            ));
        }
    }
    failures
}

#[cfg(test)]
mod tests {
    use super::super::{A, Deepest};
    use super::*;
    use ballast_geom::Vec2;

    /// A convex pair that parry finds overlapping by `depth` (cell depth 1), with our deepest
    /// contact at `ours` along parry's normal: the plain vertex-edge situation.
    fn overlapping(depth: f64, ours: f64) -> Outcome {
        Outcome {
            family: Family::Convex,
            aim: Aim::Overlap,
            cell_depth: 1.0,
            parry_dist: -depth,
            parry_normal: Vec2::Y,
            parry_axis: Some((A, 0)),
            vertex_counts: [4, 4],
            sat_depth: Some(depth),
            contacts: 1,
            deep_vertices: 0,
            deepest: Some(Deepest {
                depth: ours,
                normal: Vec2::Y,
                edge_owner: A,
                edge: 0,
            }),
            vertices_in_cells: [false, true],
            vertex_inside: true,
            retries: 0,
        }
    }

    /// A near miss: parry says apart by `gap`; ours finds nothing.
    fn apart(gap: f64) -> Outcome {
        Outcome {
            aim: Aim::NearMiss,
            parry_dist: gap,
            contacts: 0,
            deepest: None,
            vertices_in_cells: [false, false],
            vertex_inside: false,
            ..overlapping(0.0, 0.0)
        }
    }

    fn good_set() -> Vec<Outcome> {
        let mut set: Vec<Outcome> = (1..=200)
            .map(|i| overlapping(0.001 * i as f64, 0.001 * i as f64))
            .collect();
        set.extend((1..=50).map(|i| apart(0.001 * i as f64)));
        set
    }

    #[test]
    fn agreeing_pairs_pass_every_criterion() {
        let summary = summarise(&good_set());
        assert_eq!(judge(&summary, 0, false), Vec::<String>::new());
        assert_eq!(judge(&summary, 0, true), Vec::<String>::new());
        assert_eq!(summary.families[0].overlapping, 200);
        assert_eq!(summary.families[0].one_sided.depth, 100.0);
    }

    #[test]
    fn a_separated_pair_reported_overlapping_fails() {
        let mut set = good_set();
        set.push(Outcome {
            contacts: 1,
            ..apart(0.01)
        });
        let failures = judge(&summarise(&set), 0, false);
        assert_eq!(failures, ["1 separated pairs reported as overlapping"]);
    }

    #[test]
    fn a_missed_overlap_fails_only_when_a_vertex_is_inside_unless_strict() {
        let missed = |vertex_inside| Outcome {
            contacts: 0,
            deepest: None,
            vertices_in_cells: [false, false],
            vertex_inside,
            ..overlapping(0.01, 0.0)
        };
        let mut crossing = good_set();
        crossing.push(missed(false));
        assert!(judge(&summarise(&crossing), 0, false).is_empty());
        let strict = judge(&summarise(&crossing), 0, true);
        assert!(
            strict.iter().any(|f| f.contains("crossing corners")),
            "{strict:?}"
        );
        let mut inside = good_set();
        inside.push(missed(true));
        let failures = judge(&summarise(&inside), 0, false);
        assert!(
            failures.iter().any(|f| f.contains("although a vertex is inside")),
            "{failures:?}"
        );
    }

    #[test]
    fn ours_deeper_than_the_convex_mtd_fails() {
        let mut set = good_set();
        set.push(overlapping(0.01, 0.0101));
        let failures = judge(&summarise(&set), 0, false);
        assert!(
            failures
                .iter()
                .any(|f| f.contains("exceeds the convex MTD on 1 pairs")),
            "{failures:?}"
        );
    }

    #[test]
    fn agreement_below_99_percent_fails_and_at_99_passes() {
        // 2 of 200 small vertex-edge overlaps 10 % too shallow: 99 % agree, the criterion holds.
        let mut set = good_set();
        for o in set.iter_mut().take(2) {
            o.deepest.as_mut().unwrap().depth *= 0.9;
        }
        assert!(judge(&summarise(&set), 0, false).is_empty());
        // A third: 98.5 %, criteria 3 and 4 fail.
        set[2].deepest.as_mut().unwrap().depth *= 0.9;
        let failures = judge(&summarise(&set), 0, false);
        assert_eq!(failures.len(), 2, "{failures:?}");
        assert!(failures[0].contains("small overlaps") && failures[1].contains("vertex-edge"));
    }

    #[test]
    fn corner_corner_pairs_count_only_in_the_strict_criterion() {
        // Five deep corner-corner pairs (both stones' vertices in cells), ours 20 % shallow:
        // outside the vertex-edge population and above the small-overlap bound.
        let mut set = good_set();
        set.extend((0..5).map(|_| Outcome {
            vertices_in_cells: [true, true],
            ..overlapping(0.5, 0.4)
        }));
        let summary = summarise(&set);
        assert!(judge(&summary, 0, false).is_empty());
        let strict = judge(&summary, 0, true);
        assert_eq!(strict.len(), 1, "{strict:?}");
        assert!(strict[0].starts_with("convex agreement over all overlapping pairs"));
    }

    #[test]
    fn non_convex_disagreement_is_reported_not_judged_and_unplaced_pairs_fail() {
        let mut set = good_set();
        set.push(Outcome {
            family: Family::NonConvex,
            ..overlapping(0.01, 0.02)
        });
        assert!(judge(&summarise(&set), 0, false).is_empty());
        assert_eq!(
            judge(&summarise(&set), 3, false),
            ["3 pairs could not be placed in 8 poses"]
        );
        let no_convex: Vec<Outcome> = set
            .into_iter()
            .filter(|o| o.family == Family::NonConvex)
            .collect();
        let failures = judge(&summarise(&no_convex), 0, false);
        assert!(
            failures.contains(&"no convex overlapping pair".to_string()),
            "{failures:?}"
        );
    }
}
