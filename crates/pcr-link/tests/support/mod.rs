//! Helpers shared by the integration tests.

pub mod vector_fields;
