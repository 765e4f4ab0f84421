//! How the step's reused buffers grow: by an eighth, not by doubling.
//!
//! The per-contact buffers of a step (the elements, their forces and stiffnesses, the detected
//! keys, the per-body incidence) are kept from step to step and sized to the number of
//! contacts. On a settling bed that number creeps up by a few at a time; `Vec`'s amortised
//! doubling then holds up to twice what is used in every such buffer at once (on the settled
//! 1000-stone bench bed, 152 B a stone, docs/performance.md). Growing to an eighth above the new
//! length keeps the slack at 12.5 % for a few more reallocations while the count rises; a first
//! allocation is exact.

/// Makes room in `buffer` for `len` entries: exactly `len` for its first allocation, `len +
/// len / 8` when an allocation must grow.
pub fn reserve_with_slack<T>(buffer: &mut Vec<T>, len: usize) {
    if len > buffer.capacity() {
        let slack = if buffer.capacity() == 0 { 0 } else { len / 8 };
        buffer.reserve_exact(len + slack - buffer.len());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_grows_by_an_eighth_and_only_when_it_must() {
        let mut buffer: Vec<u64> = Vec::new();
        reserve_with_slack(&mut buffer, 1000);
        assert_eq!(buffer.capacity(), 1000);
        buffer.resize(1000, 0);
        reserve_with_slack(&mut buffer, 1000);
        assert_eq!(buffer.capacity(), 1000);
        reserve_with_slack(&mut buffer, 1002);
        // Doubling would give 2000.
        assert!((1127..1200).contains(&buffer.capacity()), "{}", buffer.capacity());
        let grown = buffer.capacity();
        buffer.resize(1002, 0);
        reserve_with_slack(&mut buffer, 1100);
        assert_eq!(buffer.capacity(), grown);
    }
}
