//! Seeded network initialisation that other threads cannot disturb.
//!
//! burn's flex backend keeps one random state per process ("the seed may be applied globally",
//! `Device::seed`), and burn initialises parameters lazily, on their first use. So a network
//! built after `device.seed(s)` takes its initial weights from whatever the process's random
//! state holds when it is first run: two trainings in one process (the test harness's threads,
//! a Python host running several) draw each other's numbers, and the same seed no longer gives
//! the same network. [`seeded`] holds one process-wide lock from the seed to the last draw and
//! forces every parameter's initialisation inside it.

use std::sync::Mutex;

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::{Device, Tensor};

static INIT: Mutex<()> = Mutex::new(());

/// Seeds `device` with `seed`, builds the module with `init` and initialises all its
/// parameters, under the lock.
pub fn seeded<M: Module>(device: &Device, seed: u64, init: impl FnOnce() -> M) -> M {
    let _guard = INIT.lock().unwrap_or_else(|e| e.into_inner());
    device.seed(seed);
    let module = init();
    module.visit(&mut Initialise);
    module
}

/// Touches every float parameter, which runs its lazy initialiser.
struct Initialise;

impl ModuleVisitor for Initialise {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        drop(param.val());
    }
}
