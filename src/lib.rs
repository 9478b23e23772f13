//! The `limber` command's library side: benchmark workloads shared by `limber bench` and the
//! criterion benches, so both measure exactly the same work.

pub mod bench;
