//! What the subcommands share: the arguments turned into plain options, and the output files
//! of the experiments.

use crate::cli::{LawArg, ObserveArgs, ProcessArgs, TransportArg, TransportArgs};
use crate::input::Failure;
use crate::observe::ObserveOptions;
use crate::procs::{ProcessOptions, TransportKind, TransportOptions};
use puzzle_process::TlsOptions;
use puzzle_shared::AlignLaw;
use puzzle_transport::secure::Role;

pub fn transport_kind(t: TransportArg) -> TransportKind {
    match t {
        TransportArg::Iceoryx2 => TransportKind::Iceoryx2,
        TransportArg::Zenoh => TransportKind::Zenoh,
    }
}

/// The transport options of a process that plays `role` (its certificate, with --tls).
pub fn transport_options(a: TransportArgs, role: Role) -> TransportOptions {
    TransportOptions {
        kind: transport_kind(a.transport),
        swarm: a.swarm,
        listen: a.zenoh.listen,
        connect: a.zenoh.connect,
        multicast: a.zenoh.multicast,
        tls: a.zenoh.tls.map(|dir| TlsOptions { dir, role }),
    }
}

pub fn process_options(a: ProcessArgs, role: Role) -> ProcessOptions {
    ProcessOptions {
        scenario: a.scenario.scenario,
        transport: transport_options(a.transport, role),
        spin_us: a.spin_us,
    }
}

pub fn observe_options(a: &ObserveArgs) -> ObserveOptions {
    ObserveOptions {
        record: a.record.clone(),
        view: a
            .view
            .map(|port| std::net::SocketAddr::new(a.view_address, port)),
    }
}

pub fn align_law(l: LawArg) -> AlignLaw {
    match l {
        LawArg::Staged => AlignLaw::Staged,
        LawArg::Paper => AlignLaw::Paper,
    }
}

/// Creates an experiment's output directory (and its parents).
pub fn create_out_dir(dir: &std::path::Path) -> Result<(), Failure> {
    std::fs::create_dir_all(dir).map_err(|e| {
        Failure::failed(format!(
            "{}: cannot create the output directory: {e}",
            dir.display()
        ))
    })
}

/// Writes one output file of an experiment.
pub fn write_out(path: &std::path::Path, text: String) -> Result<(), Failure> {
    std::fs::write(path, text)
        .map_err(|e| Failure::failed(format!("{}: cannot write: {e}", path.display())))
}

/// Prints `rows` as one line of JSON (an experiment's `--json`).
pub fn print_json(
    out: &mut dyn std::io::Write,
    rows: &impl serde::Serialize,
) -> Result<(), Failure> {
    writeln!(
        out,
        "{}",
        serde_json::to_string(rows).expect("rows serialise")
    )
    .map_err(crate::input::io)
}
