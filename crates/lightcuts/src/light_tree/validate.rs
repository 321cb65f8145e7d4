//! Light tree validation (placeholder).
