//! The stages strung together for the common case.
