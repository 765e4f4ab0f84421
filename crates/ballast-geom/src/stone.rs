//! Ballast stone generator from a grading curve and shape statistics. (Being written.)
