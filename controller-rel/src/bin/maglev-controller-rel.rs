//! The relative loop as its own process: estimate[k] and supervision[k] in,
//! wrench/rel[k] out (its ports: `impl runtime::Ports for ControllerRel`).

use controller_rel::ControllerRel;
use runtime::process::{self, Process};
use smc::ControllerSpec;

fn main() -> std::process::ExitCode {
    process::main("controller-rel", |p: &mut Process, spec: ControllerSpec| {
        Ok(process::run_node(p, ControllerRel::from_spec(&spec)?)?)
    })
}
