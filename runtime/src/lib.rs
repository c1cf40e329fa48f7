//! Closed-loop runtime (placeholder until the generated controller lands).
