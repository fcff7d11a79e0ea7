//! Placeholder while the reference is written.
