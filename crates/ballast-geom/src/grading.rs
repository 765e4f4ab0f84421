//! Grading curves (sieve sizes and percent passing by mass) and sieve analysis. (Being written.)
