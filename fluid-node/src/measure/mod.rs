//! Measurements of the solvers, for the tests and the benchmark tables: the validation
//! measures against published data and analytic solutions, and the dam-break throughput.

pub mod bench;
pub mod validation;
