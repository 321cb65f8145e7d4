//! Cuts (placeholder: being written).
