//! One `seed: u64` feeds every RNG: sub-seeds are derived from it by name, so adding a new
//! consumer of randomness never shifts the streams of the existing ones.

/// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective 64-bit mixer.
pub fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The sub-seed for the consumer `tag` (for example `"site"`, `"gus"`, `"shadowing"`).
pub fn derive_seed(seed: u64, tag: &str) -> u64 {
    // FNV-1a of the tag, then mixed with the seed.
    let h = tag.bytes().fold(0xCBF2_9CE4_8422_2325u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01B3)
    });
    splitmix64(seed ^ splitmix64(h))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sub_seeds_differ_by_tag_and_seed_and_are_stable() {
        assert_ne!(derive_seed(1, "site"), derive_seed(1, "gus"));
        assert_ne!(derive_seed(1, "site"), derive_seed(2, "site"));
        assert_eq!(derive_seed(7, "site"), derive_seed(7, "site"));
        // SplitMix64 of 0 is a published constant.
        assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
    }
}
