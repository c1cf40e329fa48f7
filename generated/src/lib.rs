//! The generated controller crate (placeholder until the emitter lands).
#![no_std]
