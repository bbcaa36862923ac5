//! The simulator draws from the same seeded generator as the anticipator,
//! so one seed means the same thing across the whole stack.

pub use anticipator::rng::SplitMix64 as Rng;
