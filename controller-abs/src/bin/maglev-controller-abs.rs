//! The absolute loop as its own process: estimate[k] and supervision[k] in,
//! wrench/abs[k] out (its ports: `impl runtime::Ports for ControllerAbs`).

use controller_abs::ControllerAbs;
use runtime::process::{self, Process};
use smc::ControllerSpec;

fn main() -> std::process::ExitCode {
    process::main("controller-abs", |p: &mut Process, spec: ControllerSpec| {
        Ok(process::run_node(p, ControllerAbs::from_spec(&spec)?)?)
    })
}
