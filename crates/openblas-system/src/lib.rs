//! The system OpenBLAS, linked by this crate's build script; no Rust items. `blas-src` and
//! `lapack-src` depend on it with `extern crate openblas_src;` so that the library is linked.
#![no_std]
