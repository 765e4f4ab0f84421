//! Fuzz target: arbitrary coordinates as a polygon. See [`ballast_fuzz::check_polygon_bytes`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    ballast_fuzz::check_polygon_bytes(data);
});
