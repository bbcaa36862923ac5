pub mod features;
pub mod import;
pub mod split;
