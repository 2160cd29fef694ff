//! The conformance suite against every backend.

use puzzle_transport::Transport;
use puzzle_transport::conformance::run_all;
use puzzle_transport::memory::MemoryBus;

#[test]
fn memory_backend_conforms() {
    // Each check takes fresh endpoints of one bus; a new bus per check keeps them isolated.
    let bus = std::cell::RefCell::new(MemoryBus::new());
    let mut last = usize::MAX;
    let mut make = |k: usize| -> Box<dyn Transport> {
        if k <= last {
            *bus.borrow_mut() = MemoryBus::new();
        }
        last = k;
        Box::new(bus.borrow().endpoint())
    };
    run_all(&mut make);
}
