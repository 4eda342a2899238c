//! The allocator as its own process: estimate[k], wrench/abs[k], wrench/rel[k]
//! and supervision[k] in; coils[k] out, which closes the loop at the plant
//! (its ports, in the order it reads them: `impl runtime::Ports for
//! Allocator`).

use allocator::AllocatorSpec;
use runtime::process::{self, Process};

fn main() -> std::process::ExitCode {
    process::main("allocator", |p: &mut Process, spec: AllocatorSpec| {
        Ok(process::run_node(p, spec.build()?)?)
    })
}
