//! Fuzz target: arbitrary bytes as a scene file. See [`ballast_fuzz::check_scene_bytes`].
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    ballast_fuzz::check_scene_bytes(data);
});
