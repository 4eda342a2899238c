//! The estimator as its own process: sensors[k] in, estimate[k] out (its
//! ports: `impl runtime::Ports for Estimator`).

use estimator::EstimatorSpec;
use runtime::process::{self, Process};

fn main() -> std::process::ExitCode {
    process::main("estimator", |p: &mut Process, spec: EstimatorSpec| {
        Ok(process::run_node(p, spec.build()?)?)
    })
}
