//! Gather points (placeholder: being written).
