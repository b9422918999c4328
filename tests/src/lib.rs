//! End-to-end and reproduction tests for icc live in `tests/`.
