//! Helpers shared by the integration tests (each test file that needs one declares `mod common;`).

pub mod counting_alloc;
