//! Helpers shared by the integration tests (each test file that needs one declares `mod common;`).

// Each test file that declares `mod common;` uses some of these, not all.
#[allow(dead_code)]
pub mod counting_alloc;
#[allow(dead_code)]
pub mod daemon;
